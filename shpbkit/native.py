"""Small native libraries the kit compiles on the machine that runs it (the LIGGGHTS add-on,
liggghts_inputs/addon.py; YADE's per-step kernel, yade_scripts/kernel.py): the compiler, the cache
folder and one cached, atomic build.

A library is built once per key (the caller's: the sha256 of its sources, the compiler's version line,
what it links against) into ``$SHPB_CACHE_DIR``, else ``$XDG_CACHE_HOME/shpbkit``, else
``~/.cache/shpbkit``.  It is compiled to a temporary name in that folder and renamed: a concurrent or
an interrupted build never leaves a broken library under the final name.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile


def cache_dir() -> str:
    d = os.environ.get("SHPB_CACHE_DIR")
    if d:
        return d
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "shpbkit")


def sha256_file(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def compiler(what: str, error=RuntimeError):
    """(path, ``--version`` line) of the C++ compiler ``$SHPB_CXX`` (default g++); ``error(text)``
    with one line naming ``what`` when it is not there or does not run."""
    cxx = os.environ.get("SHPB_CXX", "g++")
    path = shutil.which(cxx)
    if not path:
        raise error(f"cannot build {what}: C++ compiler {cxx!r} not found "
                    f"(install it: apt-get install g++, or tools/install-deps.sh)")
    try:
        ver = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError) as e:
        raise error(f"cannot build {what}: compiler {path} does not run ({e})") from None
    return path, (ver.splitlines() or ["?"])[0].strip()


def build_shared(what: str, stem: str, key: str, command, error=RuntimeError) -> str:
    """The path of ``<cache>/<stem>-<key>.so``, compiled now by ``command(tmp_path)`` (the compiler's
    argv writing to ``tmp_path``) if it is not there yet.  ``error(text)`` is raised with one line
    naming ``what`` when the folder is not writable or the compiler fails (its first error line)."""
    folder = cache_dir()
    path = os.path.join(folder, f"{stem}-{key}.so")
    if os.path.exists(path):
        return path
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise error(f"cannot build {what}: cache folder {folder} not writable ({e.strerror}); "
                    f"set SHPB_CACHE_DIR") from None
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}-", suffix=".so.tmp", dir=folder)
    os.close(fd)
    cmd = command(tmp)
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            first = next((ln for ln in r.stderr.splitlines() if "error" in ln), r.stderr.strip()[:300])
            raise error(f"cannot build {what}: {os.path.basename(cmd[0])} failed: {first.strip()}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
