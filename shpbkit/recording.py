"""What a run records, on either engine: the step and snapshot arithmetic, the buffers, the
progress line and the energy total.  An adapter fills a :class:`Recording` and hands it to
:func:`shpbkit.results.write_run`.

  * signals (every step it = 0 .. n_steps-1, at t = it*dt): ``time``, ``eps_i``, ``eps_t``
    (gauge strains, tension positive), ``P1``, ``P2`` [N] (compression positive), ``x1``, ``x2``
    [m] (bar face positions), ``v_i``, ``v_t`` [m/s] (x velocity of each gauge link at the whole
    step: the mean of its two elements'; with the link force it gives the chain's exact energy flux);
  * snapshots every ``every`` steps (it % every == 0): grain positions [m], velocities [m/s],
    rotations [rad], which bonds are intact, and the energy terms [J] of postprocess.schema;
  * failures: (time [s], bond index, mode, N [N], tau [N]) in the order they happened.
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional, Tuple

import numpy as np

from .engines import messages

SIGNALS = ("time", "eps_i", "eps_t", "P1", "P2", "x1", "x2", "v_i", "v_t")


def energy_terms():
    from postprocess.schema import ENERGY_TERMS
    return ENERGY_TERMS


class Recording:
    """Buffers of one run of ``model`` with time step ``dt`` [s].  ``emit`` (optional) receives the
    progress lines (:meth:`tick`); None: no progress."""

    def __init__(self, model, dt: float, emit=None):
        self.emit = emit
        p = model.params
        self.dt = dt
        self.n_steps = int(math.ceil(p.duration / dt))
        self.every = max(1, int(round(p.output_interval / dt)))
        self.n_snapshots = (self.n_steps - 1) // self.every + 1
        self.progress_every = max(1, self.n_steps // 20)
        G, B = len(model.ids_grains), len(model.bond_index)
        n, S = self.n_steps, self.n_snapshots
        self.sig: Dict[str, np.ndarray] = {k: np.zeros(n) for k in SIGNALS}
        self.snap_t = np.zeros(S)
        self.grain_position = np.zeros((S, G, 2))
        self.grain_velocity = np.zeros((S, G, 2))
        self.grain_rotation = np.zeros((S, G))
        self.bond_intact = np.zeros((S, B), dtype=np.uint8)
        self.energy: Dict[str, np.ndarray] = {k: np.zeros(S) for k in energy_terms()}
        self.failures: List[Tuple[float, int, int, float, float]] = []

    def snapshot(self, it: int) -> Optional[int]:
        """The snapshot index taken after step ``it``, or None (no snapshot at this step)."""
        return it // self.every if it % self.every == 0 else None

    def progress_due(self, it: int) -> bool:
        return it % self.progress_every == 0 or it == self.n_steps - 1

    def tick(self, it: int) -> None:
        """After step ``it``: emit the progress line when one is due (and progress is wanted)."""
        if self.emit is not None and self.progress_due(it):
            self.emit(self.progress_line(it))

    def progress_line(self, it: int) -> str:
        return messages.progress(it, self.n_steps, it * self.dt, len(self.failures))

    def fail(self, t: float, bond: int, mode: int, N: float, tau: float):
        self.failures.append((t, int(bond), int(mode), float(N), float(tau)))

    def finish(self) -> "Recording":
        """The energy total: the sum of the schema's terms, in the schema's order."""
        terms = energy_terms()
        self.energy["total"] = sum(self.energy[k] for k in terms)
        return self
