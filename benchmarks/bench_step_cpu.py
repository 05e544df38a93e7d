"""CPU seconds per all-active hydro step on one thread: an A/B measure for a shared machine.

On an oversubscribed machine the wall time of a step varies by 2x between runs; the CPU time
of a one-thread run counts only the time the step ran on a core (cache sharing with other
processes still adds noise, so interleave the builds and repeat). Prints one JSON line per case:

    OMP_NUM_THREADS=1 PYTHONPATH=src .venv/bin/python benchmarks/bench_step_cpu.py \\
        --n-side 64 --cases pressure-entropy:quintic:84 density-entropy:cubic:32 --steps 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

from pesph import _engine


def case(n_side: int, formulation: str, kernel: str, n_ngb: float, steps: int) -> dict:
    _engine.set_num_threads(1)
    g = (np.arange(n_side) + 0.5) / n_side
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(0)
    pos = (pos + rng.uniform(-0.2, 0.2, pos.shape) / n_side) % 1.0
    n = len(pos)
    p = _engine.EngineParams()
    p.hydro.formulation = formulation
    p.kernel.name = kernel
    p.kernel.n_ngb = n_ngb
    p.viscosity.scheme = "mm97"
    p.initial_conditions.periodic = True
    p.initial_conditions.box_size = [1.0, 1.0, 1.0]
    p.time_integration.time_end = 1.0
    p.time_integration.dt_max = 1e-3  # one global step: every particle active
    e = _engine.Engine(p, pos, rng.normal(0, 0.01, pos.shape), np.full(n, 1.0 / n), np.ones(n),
                       np.zeros(n), np.arange(n, dtype=np.uint64))
    cpu, phases = [], []
    for _ in range(steps):
        before = e.timings()
        t0 = time.process_time()
        e.step()
        cpu.append(time.process_time() - t0)
        after = e.timings()
        phases.append({k: after[k] - before[k] for k in ("density", "force", "tree")})
    return {"N": n, "formulation": formulation, "kernel": kernel, "n_ngb": n_ngb,
            "cpu_step_s": statistics.median(cpu),
            "wall_phase_s": {k: statistics.median(ph[k] for ph in phases) for k in phases[0]},
            "load_average": os.getloadavg()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n-side", type=int, default=64)
    ap.add_argument("--cases", nargs="+", default=["pressure-entropy:quintic:84", "density-entropy:cubic:32"],
                    help="formulation:kernel:n_ngb")
    ap.add_argument("--steps", type=int, default=3)
    a = ap.parse_args(argv)
    for spec in a.cases:
        f, k, ngb = spec.split(":")
        print(json.dumps(case(a.n_side, f, k, float(ngb), a.steps)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
