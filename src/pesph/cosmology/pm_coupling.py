"""Long-range (PM) gravity for the engine: the mesh half of TreePM at PM steps.

The engine integrates the long-range force with its own step, the largest time bin (GADGET-2's
PM step, Springel 2005 §3.2): at every PM step boundary ``engine.long_range_due`` is true inside
the step hook, and this hook computes the PM acceleration of every particle at the current
positions (:class:`pesph.cosmology.pm.PMSolver`, same split scale r_s as the tree's short-range
force) and hands it to ``engine.set_long_range_acc``; the engine applies the closing and opening
long-range half-kicks. Frames: comoving positions and -grad_x phi_c with comoving masses; the
engine's gravity kick factor int dt/a turns it into the change of w = a^2 dx/dt.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from .pm import PMSolver


def default_mesh(n_particles_per_type, minimum: int = 16) -> int:
    """Power of two >= 2 N^(1/3) for the most numerous particle type (2x the mean spacing)."""
    n = max(int(x) for x in n_particles_per_type)
    target = 2.0 * n ** (1.0 / 3.0)
    return max(minimum, 1 << int(math.ceil(math.log2(max(target, 1.0)))))


class LongRangeGravity:
    """Step hook computing the PM force when the engine asks for it.

    Parameters
    ----------
    n_mesh : int
        Mesh cells per side.
    box_size : float
        Comoving periodic box side (cubic boxes only).
    G : float
        Gravitational constant in internal units.
    r_split_cells : float
        r_s in mesh cells (the engine's ``r_split`` must equal :attr:`r_split`).
    workers : int
        FFT threads.
    """

    def __init__(self, n_mesh: int, box_size: float, G: float, r_split_cells: float = 1.25,
                 workers: int = 1):
        self.solver = PMSolver(n_mesh, box_size, G=G, r_s_cells=r_split_cells, workers=max(1, workers))
        self.r_split = self.solver.r_s
        self.calls = 0
        self.seconds = 0.0

    def _apply(self, engine) -> None:
        t0 = _time.perf_counter()
        acc = self.solver.accelerations(np.asarray(engine.pos), np.asarray(engine.mass))
        engine.set_long_range_acc(np.ascontiguousarray(acc, dtype=np.float64))
        self.calls += 1
        self.seconds += _time.perf_counter() - t0

    def start(self, engine) -> None:
        """Opening long-range half-kick of the first PM step (right after building the engine)."""
        if engine.long_range_due:
            self._apply(engine)

    def __call__(self, engine) -> None:
        if engine.long_range_due:
            self._apply(engine)
