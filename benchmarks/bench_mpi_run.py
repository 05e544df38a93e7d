"""Strong scaling of a whole `pesph run` (the run driver, docs/mpi.md): a periodic Sedov blast in an
n1^3 jittered lattice (DESPH, cubic kernel, 32 neighbours, the time-step limiter), run for a fixed
number of steps; reports the wall seconds of the steps (start-up and the first step excluded),
the communication share (time in the exchanges, waiting included) and the bytes sent per step.

Usage (compare on the same, otherwise idle, machine)::

    OMP_NUM_THREADS=1 python benchmarks/bench_mpi_run.py --n1 32 --threads 1            # 1 x 1
    OMP_NUM_THREADS=2 python benchmarks/bench_mpi_run.py --n1 32 --threads 2            # 1 x 2
    OMP_NUM_THREADS=1 mpiexec -n 2 python benchmarks/bench_mpi_run.py --n1 32 --threads 1  # 2 x 1

Each writes one JSON line to stdout (rank 0) with the configuration and the numbers, and the
machine's load average at start and end (strong scaling means nothing on a busy machine).

``--params FILE`` runs a given parameter file instead (its ICs relative to the file, as `pesph run`
reads them), e.g. the 2x32^3 TreePM box, with gravity across domains::

    OMP_NUM_THREADS=1 mpiexec -n 2 python benchmarks/bench_mpi_run.py --params \
        examples/cosmo/adiabatic_2x32.yml --steps 30 --threads 1
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import yaml


def sedov_ic(path: Path, n1: int) -> None:
    from pesph.io import write_ic

    g = (np.arange(n1) + 0.5) / n1
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos = np.mod(pos + np.random.default_rng(1).normal(0.0, 0.05 / n1, pos.shape), 1.0)
    n = len(pos)
    u = np.full(n, 1e-5)
    hot = np.argsort(np.sum((pos - 0.5) ** 2, axis=1), kind="stable")[:32]
    u[hot] += 1.0 / (32.0 / n)
    write_ic(path, pos, np.zeros_like(pos), np.full(n, 1.0 / n), u, box_size=1.0, overwrite=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n1", type=int, default=32)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--params", type=Path, default=None,
                    help="run this parameter file (its snapshots and restarts off) instead of the "
                         "Sedov blast")
    args = ap.parse_args()
    from pesph.driver import Simulation
    from pesph.parallel import is_serial, world
    from pesph.parallel.run import DistributedSimulation

    comm = world()
    rank = 0 if is_serial(comm) else comm.Get_rank()
    size = 1 if is_serial(comm) else comm.Get_size()
    load0 = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix="pesph-bench-")) if rank == 0 else None
    work = Path(comm.bcast(str(work), root=0)) if size > 1 else work
    n_particles = args.n1**3
    if rank == 0 and args.params is not None:
        cfg = yaml.safe_load(args.params.read_text())
        ic = Path(cfg["InitialConditions"]["file"])
        cfg["InitialConditions"]["file"] = str(ic if ic.is_absolute()
                                               else (args.params.parent / ic).resolve())
        cfg["Snapshots"] = {"redshifts": []} if cfg.get("Cosmology", {}).get("enabled") \
            else {"delta_time": 1e30}
        cfg["Restarts"] = {"enabled": False, "every_wall_minutes": 0}
        cfg["Statistics"] = {"every_n_steps": 1000}
        cfg.setdefault("Runtime", {})["threads"] = args.threads
        (work / "params.yml").write_text(yaml.safe_dump(cfg))
    elif rank == 0:
        sedov_ic(work / "ic.hdf5", args.n1)
        (work / "params.yml").write_text(yaml.safe_dump({
            "Hydro": {"preset": "desph"}, "Kernel": {"name": "cubic", "n_ngb": 32},
            "TimeIntegration": {"time_end": 0.05, "courant": 0.2},
            "InitialConditions": {"file": "ic.hdf5", "periodic": True},
            "Statistics": {"every_n_steps": 1000}, "Restarts": {"enabled": False},
            "Runtime": {"threads": args.threads}}))
    if size > 1:
        comm.Barrier()
        sim = DistributedSimulation(work / "params.yml", work / "out")
    else:
        sim = Simulation(work / "params.yml", work / "out")
    sim.run(max_steps=args.steps)
    if rank == 0:
        with open(work / "out" / "timings.csv", newline="") as f:
            rows = list(csv.DictReader(f))[1:]  # the first step warms up
        wall = np.array([float(r["wall"]) for r in rows])
        comm_s = np.array([float(r.get("comm", 0.0) or 0.0) for r in rows])
        sent = np.array([float(r.get("comm_bytes", 0.0) or 0.0) for r in rows])
        active = np.array([int(r["n_active"]) for r in rows])
        summary = json.loads((work / "out" / "timings_summary.json").read_text()) \
            if (work / "out" / "timings_summary.json").exists() else {}
        phases = {k: float(sum(float(r[k]) for r in rows)) for k in rows[0]
                  if k not in ("step", "time", "dt", "n_active", "wall", "comm", "comm_max",
                               "comm_bytes", "imbalance")} if rows else {}
        print(json.dumps({
            "problem": str(args.params) if args.params else f"sedov {args.n1}^3",
            "n": int(summary.get("n_particles", n_particles)),
            "ranks": size, "phases_s": phases,
            "exchange_s_by_stage": [r.get("exchange_seconds_by_stage", {})
                                    for r in summary.get("per_rank", [])], "threads": args.threads, "steps": len(rows),
            "wall_s": float(wall.sum()), "s_per_step": float(wall.mean()),
            "updates_per_s": float(active.sum() / wall.sum()),
            "comm_share": float(comm_s.sum() / wall.sum()),
            "bytes_per_step_per_rank": float(sent.mean() / size),
            "loadavg_start": load0, "loadavg_end": os.getloadavg()}))
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
