"""The fingerprint of what computes a result: ``physics_sha256``, stored in every simulation file.

A sweep's resume (shpbkit.sweep.finished) trusts a finished file when its parameters, engine and
engine version, calibration and data checksum match *and* it was computed by the same sources: the
SHA-256 over the files below (their paths and contents).  A commit that changes only the batch
tools, the postprocessor's analysis or the docs leaves the fingerprint, and so every finished run,
as it is; one that touches the model, an adapter, the criterion, the writer or the calibration
changes it.  Files without the attribute (older kits) fall back to the kit's commit."""
from __future__ import annotations

import glob
import hashlib
import os
from typing import List, Optional

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCES = ("shpbkit/*.py", "shpbkit/engines/*.py", "shpbkit/calibration.json", "shpbkit/packings/*",
           "yade_scripts/*.py", "liggghts_inputs/*.py", "liggghts_inputs/addon/*.cpp", "postprocess/schema.py", "postprocess/provenance.py")
# batch and report tools: they choose and summarise runs, they do not compute one
NOT_PHYSICS = {"shpbkit/sweep.py", "shpbkit/reproduce.py", "shpbkit/resolution.py", "shpbkit/bench.py",
               "shpbkit/crosscheck.py", "shpbkit/executors.py", "shpbkit/cli.py", "shpbkit/calibrate.py",
               "shpbkit/table.py", "shpbkit/fingerprint.py", "yade_scripts/bench_step.py",
               "yade_scripts/calibrate.py", "yade_scripts/calibrate_lattice.py"}
_CACHE: dict = {}


def physics_files(root: str = ROOT) -> List[str]:
    out = set()
    for pat in SOURCES:
        for f in glob.glob(os.path.join(root, pat)):
            rel = os.path.relpath(f, root).replace(os.sep, "/")
            if os.path.isfile(f) and rel not in NOT_PHYSICS and "__pycache__" not in rel:
                out.add(rel)
    return sorted(out)


def physics_sha256(root: Optional[str] = None) -> str:
    """SHA-256 (hex) over the path and content of every file of :func:`physics_files`; computed once
    per process."""
    root = root or ROOT
    if root not in _CACHE:
        h = hashlib.sha256()
        for rel in physics_files(root):
            with open(os.path.join(root, rel), "rb") as fh:
                data = fh.read()
            h.update(rel.encode() + b"\0" + hashlib.sha256(data).digest())
        _CACHE[root] = h.hexdigest()
    return _CACHE[root]
