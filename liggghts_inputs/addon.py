"""Build (once per machine) and load the kit's LIGGGHTS add-on, liggghts_inputs/addon/shpb_addon.cpp.

The add-on derives from LIGGGHTS (GPL-2.0-or-later): the kit ships its source and compiles it here,
against Debian's ``libliggghts-dev`` headers and ``libopenmpi-dev``'s ``mpi.h``, linked with the
installed ``libliggghts.so.3`` (no LIGGGHTS rebuild):

    g++ -O2 -fPIC -shared -std=c++11 -DOMPI_SKIP_MPICXX -I<liggghts headers> -I<mpi headers>
        -o libshpb_addon.so shpb_addon.cpp <libliggghts.so.3>

The library is cached in ``$XDG_CACHE_HOME/shpbkit`` (default ``~/.cache/shpbkit``) under a key
made of the sha256 of the source, the LIGGGHTS library (its bytes' sha256) and the compiler's
``--version`` line: a changed source, library or compiler builds a new one.  It is written to a
temporary name and renamed (atomic: a concurrent build or an interrupted one never leaves a broken
library under the final name).  If it cannot be built, :class:`AddonError` says in one line which
piece is missing (compiler, header folder, library) or shows the compiler's first error.

Environment (build-time only; none of these changes a result): ``SHPB_CXX`` (compiler, default
``g++``), ``SHPB_LIGGGHTS_INCLUDE``, ``SHPB_MPI_INCLUDE``, ``SHPB_LIGGGHTS_LIB``, ``SHPB_CACHE_DIR``.

    /usr/bin/python3 -m liggghts_inputs.addon      # build (or find) it, print its path
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import sys

from shpbkit.native import build_shared, cache_dir, compiler, sha256_file as _sha256_file

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(HERE, "addon", "shpb_addon.cpp")
DEFAULT_LIB = "/lib/x86_64-linux-gnu/libliggghts.so.3"
DEFAULT_INCLUDE = "/usr/include/liggghts"
MPI_INCLUDE_CANDIDATES = ("/usr/lib/x86_64-linux-gnu/openmpi/include", "/usr/include/x86_64-linux-gnu/openmpi",
                          "/usr/include/openmpi")


class AddonError(RuntimeError):
    """The add-on cannot be built or loaded (one line: what is missing and how to get it)."""
    user_error = True


def liggghts_lib() -> str:
    return os.environ.get("SHPB_LIGGGHTS_LIB", DEFAULT_LIB)


def _mpi_include() -> str:
    d = os.environ.get("SHPB_MPI_INCLUDE")
    if d:
        return d
    for c in MPI_INCLUDE_CANDIDATES:
        if os.path.exists(os.path.join(c, "mpi.h")):
            return c
    return MPI_INCLUDE_CANDIDATES[0]


def build_inputs():
    """(compiler path, compiler version line, LIGGGHTS include dir, MPI include dir, library);
    AddonError naming the first missing piece."""
    cxx_path, cxx_version = compiler("the LIGGGHTS add-on", AddonError)
    inc = os.environ.get("SHPB_LIGGGHTS_INCLUDE", DEFAULT_INCLUDE)
    if not os.path.exists(os.path.join(inc, "fix.h")):
        raise AddonError(f"cannot build the LIGGGHTS add-on: LIGGGHTS headers not found in {inc} "
                         f"(install them: apt-get install libliggghts-dev)")
    mpi = _mpi_include()
    if not os.path.exists(os.path.join(mpi, "mpi.h")):
        raise AddonError(f"cannot build the LIGGGHTS add-on: mpi.h not found in {mpi} "
                         f"(install it: apt-get install libopenmpi-dev)")
    lib = liggghts_lib()
    if not os.path.exists(lib):
        raise AddonError(f"cannot build the LIGGGHTS add-on: LIGGGHTS library {lib} not found "
                         f"(install it: apt-get install libliggghts3)")
    return cxx_path, cxx_version, inc, mpi, lib


def addon_key(cxx_version: str, lib: str) -> str:
    h = hashlib.sha256()
    h.update(_sha256_file(SOURCE).encode())
    h.update(b"\0" + _sha256_file(lib).encode())
    h.update(b"\0" + cxx_version.encode())
    return h.hexdigest()[:20]


def build(verbose: bool = False) -> str:
    """The path of the compiled add-on (built now if not cached)."""
    cxx, cxx_version, inc, mpi, lib = build_inputs()
    key = addon_key(cxx_version, lib)
    existed = os.path.exists(os.path.join(cache_dir(), f"libshpb_addon-{key}.so"))
    path = build_shared("the LIGGGHTS add-on", "libshpb_addon", key,
                        lambda tmp: [cxx, "-O2", "-fPIC", "-shared", "-std=c++11", "-DOMPI_SKIP_MPICXX", f"-I{inc}",
                                     f"-I{mpi}", "-o", tmp, SOURCE, lib], error=AddonError)
    if verbose and not existed:
        print("built " + path, file=sys.stderr)
    return path


_LOADED = {}


def _preload_liggghts():
    """libmpi and libliggghts.so.3 with global symbols (the add-on links against both)."""
    try:
        ctypes.CDLL("libmpi.so.40", mode=ctypes.RTLD_GLOBAL)
    except OSError:
        pass
    ctypes.CDLL(liggghts_lib(), mode=ctypes.RTLD_GLOBAL)


def load():
    """ctypes handle of the add-on (RTLD_GLOBAL, in the process that has loaded libliggghts.so.3)."""
    path = build()
    if path not in _LOADED:
        _preload_liggghts()
        try:
            L = ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
        except OSError as e:
            raise AddonError(f"cannot load the LIGGGHTS add-on {path}: {e}") from None
        vp, ip, dp = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        P_i, P_d = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
        L.shpb_register.argtypes = [vp]
        L.shpb_fix.argtypes = [vp, ctypes.c_char_p]
        L.shpb_fix.restype = vp
        L.shpb_set_atoms.argtypes = [vp, ip, P_i, P_d, P_d, P_d, ip, P_i]
        L.shpb_set_params.argtypes = [vp, P_d, P_i]
        L.shpb_add_interaction.argtypes = [vp, ip, ip, ip, ip, ip, dp, dp, dp, dp, dp, dp, ip]
        L.shpb_add_bar_pair.argtypes = [vp, ip, ip, dp, dp, dp]
        L.shpb_configure_done.argtypes = [vp]
        L.shpb_last_step.argtypes = [vp]
        L.shpb_last_step.restype = ctypes.c_long
        L.shpb_signals.argtypes = [vp, ip, ip, P_d]
        L.shpb_nfail.argtypes = [vp]
        L.shpb_failures.argtypes = [vp, ip, ip, P_d]
        L.shpb_snapshot.argtypes = [vp, ip, P_d, P_d, P_d, ctypes.POINTER(ctypes.c_ubyte), P_d]
        L.shpb_ncontacts.argtypes = [vp]
        L.shpb_interaction_state.argtypes = [vp, ip, P_d]
        L.shpb_criterion.argtypes = [ip, P_d, P_d, P_d, dp, P_i, P_i]
        L.shpb_addon_version.restype = ctypes.c_char_p
        _LOADED[path] = L
    return _LOADED[path]


def source_hash() -> str:
    return _sha256_file(SOURCE)[:12]


if __name__ == "__main__":
    try:
        print(build(verbose=True))
    except AddonError as e:
        print(f"ERROR: {e}", file=sys.stderr)
        sys.exit(2)
