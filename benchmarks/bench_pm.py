"""Time per PM long-range force evaluation (CIC assign + FFTs + gradient + CIC interpolation).

Usage: PYTHONPATH=src python benchmarks/bench_pm.py [--repeat 3]
Particles are uniform random in a unit box; the timing is the best of ``--repeat`` calls.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pesph.cosmology.pm import PMSolver


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'N_part':>8} {'mesh':>5} {'workers':>7} {'gradient':>8} {'seconds':>9}")
    for n_p in (32, 64, 128):
        pos = rng.random((n_p**3, 3))
        m = np.full(n_p**3, 1.0 / n_p**3)
        for n_mesh in (64, 128):
            for workers in (1, 2):
                for grad in ("fd4", "ik"):
                    pm = PMSolver(n_mesh, 1.0, G=1.0, gradient=grad, workers=workers)
                    best = np.inf
                    for _ in range(args.repeat):
                        t0 = time.perf_counter()
                        pm.accelerations(pos, m)
                        best = min(best, time.perf_counter() - t0)
                    print(f"{n_p:>6}^3 {n_mesh:>4}^3 {workers:>7} {grad:>8} {best:>9.3f}")


if __name__ == "__main__":
    main()
