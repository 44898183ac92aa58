"""LIGGGHTS (cross-check): the adapter is liggghts_inputs/shpb_liggghts.py, a ctypes driver on
libliggghts; serial by default, MPI with ``--engine-option mpi_ranks=N``."""
from __future__ import annotations

from .base import MPI, Engine, EngineOptions, DEFAULT_OPTIONS

# Serial: loading libmpi starts OpenMPI's singleton mode, which spawns `orted` (listening on
# 0.0.0.0, [::]) and opens a TCP transport (0.0.0.0:1024).  No orted, no TCP transport: nothing
# listens, and the result files are bitwise the same (docs/engines.md).
SERIAL_MPI_ENV = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader"}


class LiggghtsEngine(Engine):
    name = "liggghts"
    description = ("LIGGGHTS-PUBLIC (ctypes driver): harmonic bonds without shear spring + the kit's "
                   "criterion (tau = 0); no damping; MPI")
    adapter = "liggghts_inputs.shpb_liggghts"
    capabilities = frozenset({MPI})
    option_names = ("face_radius", "mpi_ranks", "drop_bond_shear")

    def check(self, params, options: EngineOptions = DEFAULT_OPTIONS) -> None:
        if params.specimen == "packing":   # its face spheres and neighbour lists are set up for the lattice
            from ..errors import ParameterError
            raise ParameterError("specimen", params.specimen, "'lattice' or 'none' on engine liggghts "
                                 "(a random packing runs on yade)")
        super().check(params, options)

    def run(self, job, emit):
        # its adapter still carries its own copy of the run template (run_job)
        return self.load_adapter().run_job(job, emit)

    def environment(self, options: EngineOptions = DEFAULT_OPTIONS):
        return dict(SERIAL_MPI_ENV) if options.mpi_ranks == 1 else {}
