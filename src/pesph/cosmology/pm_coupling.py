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

import logging

import numpy as np

from pesph.subgrid import RunSetup, SubgridModule, register

log = logging.getLogger("pesph")


def default_mesh(n_particles_per_type, minimum: int = 16) -> int:
    """Power of two >= 2 N^(1/3) for the most numerous particle type (2x the mean spacing)."""
    n = max(int(x) for x in n_particles_per_type)
    target = 2.0 * n ** (1.0 / 3.0)
    return max(minimum, 1 << int(math.ceil(math.log2(max(target, 1.0)))))


class LongRangeGravity(SubgridModule):
    """The ``long_range_gravity`` module: computes the PM force when the engine asks for it.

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
        from .pm import PMSolver  # SciPy's FFT only in runs with a PM

        self.solver = PMSolver(n_mesh, box_size, G=G, r_s_cells=r_split_cells, workers=max(1, workers))
        self.r_split = self.solver.r_s
        self.calls = 0
        self.seconds = 0.0
        #: the mesh set-up, stored in restart files so a continuation uses the same mesh
        self.setup = {"n_mesh": int(n_mesh), "box_size": float(box_size), "G": float(G),
                      "r_split_cells": float(r_split_cells), "r_split": float(self.r_split)}

    name = "long_range_gravity"

    def engine_params(self) -> dict:
        return {"Gravity": {"long_range": True, "r_split": float(self.r_split)}}

    def get_state(self) -> dict:
        return dict(self.setup)

    def after_forces(self, engine) -> None:
        self(engine)

    #: In a run across domains (pesph.parallel.run): a callable(pos, mass) -> the long-range
    #: accelerations of this rank's own particles (not its ghosts, copies of other ranks'
    #: particles) from every rank's: the slab PM (pesph.parallel.pm_slabs.SlabPM) or the whole
    #: mesh summed over the ranks. None on one rank.
    across_domains = None

    def _apply(self, engine) -> None:
        t0 = _time.perf_counter()
        pos, mass = np.asarray(engine.pos), np.asarray(engine.mass)
        if self.across_domains is None:
            acc = self.solver.accelerations(pos, mass)
        else:
            ghost = np.asarray(engine.ghost)
            own = np.flatnonzero(ghost == 0) if len(ghost) == len(pos) else np.arange(len(pos))
            acc = np.zeros((len(pos), 3))
            acc[own] = self.across_domains(pos[own], mass[own])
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


@register("long_range_gravity", order=10)
def _long_range_module(config, setup: RunSetup) -> LongRangeGravity | None:
    """The PM half of TreePM in periodic runs with gravity (docs/gravity.md)."""
    from pesph.config.engine_params import gravitational_constant
    from pesph.errors import ConfigError

    if not (config.Gravity.enabled and config.InitialConditions.periodic):
        return None
    workers = setup.threads or 1
    if setup.restart_state is not None:
        st = setup.restart_state
        return LongRangeGravity(int(st["n_mesh"]), float(st["box_size"]), float(st["G"]),
                                float(st["r_split_cells"]), workers=workers)
    box = setup.box_size
    if box is None or not (box[0] == box[1] == box[2]):
        raise ConfigError(f"{config.source}: TreePM gravity needs a cubic periodic box, got {box}")
    n_mesh = config.Gravity.pm_mesh or default_mesh(setup.type_counts)
    G = config.Gravity.G if config.Gravity.G is not None else gravitational_constant(config.Units)
    module = LongRangeGravity(int(n_mesh), float(box[0]), float(G),
                              float(config.Gravity.r_split_cells), workers=workers)
    log.info("TreePM: %d^3 mesh, r_s = %g, tree cut %g", n_mesh, module.r_split,
             config.Gravity.r_cut_factor * module.r_split)
    return module
