"""Build (once per machine) and load the kit's per-step kernel for YADE runs,
yade_scripts/native/shpb_yade_kernel.cpp: the criterion on every intact bond, read from YADE's
memory through the bond view (yade_scripts/bond_view.py), in one call instead of a dozen numpy
calls (docs/engines.md, "YADE's fast path").  Plain C++, no YADE header:

    g++ -O2 -fPIC -shared -ffp-contract=off -o libshpb_yade_kernel.so shpb_yade_kernel.cpp

cached like the LIGGGHTS add-on (shpbkit/native.py) under a key of the source's sha256 and the
compiler's version line.  The same operations as the numpy path in the same order, no fused
multiply-add: the same bits (tests/test_yade_fastpath.py).  If it cannot be built or loaded, the
scene uses the numpy path and says so in one WARNING line.  ``SHPB_CXX`` names the compiler
(default g++).

    /usr/bin/python3 -m yade_scripts.kernel      # build (or find) it, print its path
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import sys

import numpy as np

from shpbkit.native import build_shared, compiler, sha256_file

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(HERE, "native", "shpb_yade_kernel.cpp")


class KernelError(RuntimeError):
    """The kernel cannot be built or loaded (one line: what is missing)."""


def build() -> str:
    path, version = compiler("the YADE kernel", KernelError)
    key = hashlib.sha256((sha256_file(SOURCE) + "\0" + version).encode()).hexdigest()[:20]
    return build_shared("the YADE kernel", "libshpb_yade_kernel", key,
                        lambda tmp: [path, "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-o", tmp, SOURCE],
                        error=KernelError)


_LOADED = {}


def load():
    """ctypes handle of the kernel (built now if not cached)."""
    path = build()
    if path not in _LOADED:
        try:
            L = ctypes.CDLL(path)
        except OSError as e:
            raise KernelError(f"cannot load the YADE kernel {path}: {e}") from None
        vp = ctypes.c_void_p
        L.shpb_yade_check.argtypes = [vp, vp, ctypes.c_long, vp, vp, vp, vp, vp, vp, vp]
        L.shpb_yade_check.restype = ctypes.c_long
        L.shpb_yade_kernel_version.restype = ctypes.c_char_p
        _LOADED[path] = L
    return _LOADED[path]


class Check:
    """The criterion of a fixed selection of bonds through the kernel: ``base`` is the view's
    address, ``flat`` its indices (pen, shear x, y, z of each bond: 4 n), ``kn``, ``unp``, ``St``,
    ``env`` per bond.  ``self()`` returns the number of bonds that fail; ``pen``, ``tau2`` and
    ``bad`` (booleans) then hold every bond's values.  The arrays are kept (their memory is what
    the kernel reads)."""

    def __init__(self, lib, view, flat, kn, unp, St, env):
        n = len(kn)
        flat = np.ascontiguousarray(flat, dtype=np.int64)
        if len(flat) != 4 * n:
            raise ValueError(f"kernel check: {len(flat)} indices for {n} bonds (4 per bond expected)")
        if n and (int(flat.min()) < 0 or int(flat.max()) >= len(view)):
            raise ValueError("kernel check: an index outside the view")
        self._keep = [view, flat] + [np.ascontiguousarray(a, dtype=float) for a in (kn, unp, St, env)]
        self.pen, self.tau2 = np.empty(n), np.empty(n)
        self._bad = np.zeros(n, dtype=np.uint8)
        self.bad = self._bad.view(bool)
        ptr = [a.ctypes.data for a in self._keep]
        self._fn = lib.shpb_yade_check
        self._args = (ptr[0], ptr[1], n, ptr[2], ptr[3], ptr[4], ptr[5], self.pen.ctypes.data,
                      self.tau2.ctypes.data, self._bad.ctypes.data)

    def __call__(self) -> int:
        return self._fn(*self._args)


if __name__ == "__main__":
    try:
        print(build())
    except KernelError as e:
        print(f"ERROR: {e}", file=sys.stderr)
        sys.exit(2)
