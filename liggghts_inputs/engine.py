"""LIGGGHTS as the kit sees it: this folder is the engine's whole plugin (this class; its adapter
liggghts_inputs/shpb_liggghts.py, a ctypes driver on libliggghts with the kit's C++ add-on
liggghts_inputs/addon/shpb_addon.cpp: YADE's CohFrict bonds and contacts, the kit's criterion and
the recording, compiled on this machine by liggghts_inputs/addon.py), registered by its last line, read when shpbkit/engines/__init__.py imports it.  This module loads nothing of LIGGGHTS."""
from __future__ import annotations

from shpbkit.engines.base import BOND_SHEAR, DEFAULT_OPTIONS, Engine, EngineOptions, register

# Serial: loading libmpi starts OpenMPI's singleton mode, which spawns `orted` (listening on
# 0.0.0.0, [::]) and opens a TCP transport (0.0.0.0:1024).  No orted, no TCP transport: nothing
# listens, and the result files are bitwise the same (docs/engines.md).
SERIAL_MPI_ENV = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader"}


class LiggghtsEngine(Engine):
    name = "liggghts"
    description = ("LIGGGHTS-PUBLIC + the kit's C++ add-on: YADE's CohFrict bonds (normal + shear springs) and "
                   "frictional contacts, flat bar faces, the kit's criterion; no damping; serial")
    adapter = "liggghts_inputs.shpb_liggghts"
    capabilities = frozenset({BOND_SHEAR})
    # drop_bond_shear stays as an explicit choice of another model (bonds without shear springs)
    option_names = ("drop_bond_shear",)

    def check(self, params, options: EngineOptions = DEFAULT_OPTIONS) -> None:
        if params.specimen == "packing":   # the add-on's scene is set up for the lattice (and 'none')
            from shpbkit.errors import ParameterError
            raise ParameterError("specimen", params.specimen, "'lattice' or 'none' on engine liggghts "
                                 "(a random packing runs on yade)")
        super().check(params, options)

    def environment(self, options: EngineOptions = DEFAULT_OPTIONS):
        return dict(SERIAL_MPI_ENV)


# the registry line (the package shpbkit.engines imports this module)
register(LiggghtsEngine())
