"""Cost of the on-the-fly friends-of-friends (cpp/src/subgrid/fof.cpp) against one gravity
evaluation of the same particles.

Two set-ups:

``--snapshot SNAP --config YAML`` (the real one): the run of YAML (e.g. the ``used_parameters.yml``
of a cosmological run with ezw winds) started from its snapshot SNAP as initial conditions, inside
its first step. When the run tracks accretion (``Tracking.accretion``, on by default in comoving
runs with star formation), the tracking module's find of that step (its FoF, which the winds
share, and its membership pass: one sample each) is reported too. FoF: the winds module's own call (its linking length, on the engine's tree of the
step), ``--repeat`` times, best of them. Gravity: one evaluation for every particle as the step
does it for its active ones (``_engine.tree_gravity`` on the engine's positions, with its
softenings at this epoch, TreePM split, relative opening criterion from the engine's last
accelerations, leaf size and per-particle walk; node multipoles + walk, its own tree build
reported apart since the FoF walks the engine's tree) plus the run's PM solve
(``PMSolver.accelerations``: CIC assignment, FFTs, gradient, interpolation), best of
``--repeat``.

The synthetic one (without ``--snapshot``): a periodic unit box of N = 2 n^3 particles (half gas, half dark matter), clustered like a late-time
cosmological box: a fraction `--clustered` of them in 300 Gaussian clumps whose sizes follow a
power law (3e-4 - 3e-3 box), the rest uniform. FoF: linking length 0.04 of the mean dark-matter
separation (Huang et al. 2019 §4.1), called inside a step hook of an engine (its tree holds every
particle), best of `--repeat` calls. Gravity: `_engine.tree_gravity` with the TreePM short-range
split of an n^3 mesh (r_s = 1.25 cells, cut 4.5 r_s) and the relative opening criterion (a_old from
a Barnes-Hut pass), i.e. the tree part of one gravity evaluation of a TreePM step with every
particle active (tree build + moments + walk, the binding's timers; the PM is not counted).

Usage:
    PYTHONPATH=src .venv/bin/python benchmarks/bench_fof.py [--n 32] [--threads 1 2]
        [--json benchmarks/results/fof_<host>.json]
    PYTHONPATH=src .venv/bin/python benchmarks/bench_fof.py --snapshot SNAP --config YAML
        [--threads 1 2] [--repeat 3] [--json benchmarks/results/fof_snapshot_<host>.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from pesph import _engine


def clustered_box(n_side: int, clustered: float, seed: int = 1):
    rng = np.random.default_rng(seed)
    n = 2 * n_side**3
    n_cl = int(clustered * n)
    centres = rng.uniform(0, 1, (300, 3))
    sizes = 3e-4 * 10.0 ** rng.uniform(0, 1, 300)
    which = rng.integers(0, 300, n_cl)
    pos = np.concatenate([(centres[which] + rng.normal(0, 1, (n_cl, 3)) * sizes[which, None]) % 1.0,
                          rng.uniform(0, 1, (n - n_cl, 3))])
    rng.shuffle(pos)
    types = np.zeros(n, dtype=np.uint8)
    types[n // 2:] = 1
    return pos, types


def run(n_side: int, threads: int, clustered: float, repeat: int) -> dict:
    _engine.set_num_threads(threads)
    pos, types = clustered_box(n_side, clustered)
    n = len(pos)
    mass = np.full(n, 1.0 / n)
    eps = np.full(n, 0.02 / n_side)
    r_split = 1.25 / n_side
    p = _engine.EngineParams()
    p.hydro.formulation, p.kernel.name, p.kernel.n_ngb = "density-entropy", "cubic", 32
    p.initial_conditions.periodic, p.initial_conditions.box_size = True, [1.0, 1.0, 1.0]
    p.time_integration.time_end = 1.0
    grav = p.gravity
    grav.enabled, grav.softening, grav.long_range, grav.r_split, grav.G = \
        True, [0.02 / n_side] * 6, True, r_split, 1e-8
    e = _engine.Engine(p, pos, np.zeros_like(pos), mass, np.ones(n), np.zeros(n),
                       np.arange(n, dtype=np.uint64), types)
    zero = np.zeros((n, 3))
    e.set_long_range_acc(zero)
    link = 0.04 * (1.0 / (n // 2)) ** (1.0 / 3.0)
    times, groups = [], {}

    def hook(eng):
        if eng.long_range_due:
            eng.set_long_range_acc(zero)
        for _ in range(repeat):
            t0 = time.perf_counter()
            root, _ = eng.friends_of_friends(link)
            times.append(time.perf_counter() - t0)
        counts = np.bincount(root)
        groups.update(n_groups=int(np.count_nonzero(counts)),
                      n_groups_20=int(np.count_nonzero(counts >= 20)),
                      largest=int(counts.max()))

    e.step(hook)
    bh = _engine.tree_gravity(pos, mass, eps, G=1.0, r_split=r_split, periodic=True,
                              box=[1.0, 1.0, 1.0])
    grav = []
    for _ in range(repeat):
        g = _engine.tree_gravity(pos, mass, eps, G=1.0, r_split=r_split, periodic=True,
                                 box=[1.0, 1.0, 1.0], acc_old=bh["acc"])
        grav.append(g["t_tree"] + g["t_moments"] + g["t_walk"])
    out = {"n": n, "threads": threads, "clustered": clustered, "linking_length": link,
           "fof_s": min(times), "gravity_tree_s": min(grav), **groups}
    out["fof_over_gravity"] = out["fof_s"] / out["gravity_tree_s"]
    return out


def run_snapshot(snapshot: str, config: str, threads: int, repeat: int) -> dict:
    """The run of ``config`` from ``snapshot``, FoF against gravity in its first step (module
    docstring)."""
    import tempfile

    import yaml

    from pesph.cosmology.pm_coupling import LongRangeGravity
    from pesph.driver import Simulation
    from pesph.subgrid.winds import WindsModule

    out: dict = {}
    find = WindsModule.find_galaxies

    def measured_find(self, engine):
        fof = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            root, _ = engine.friends_of_friends(self.linking_length)
            fof.append(time.perf_counter() - t0)
        counts = np.bincount(root)
        # one gravity evaluation of every particle as the engine's step does it for its active
        # ones: its softenings at this epoch, its TreePM split and opening criterion (relative,
        # from the accelerations of the last evaluation), its leaf size and walk
        g = engine.params.gravity
        typ = np.minimum(np.asarray(engine.type), 5)
        eps = np.minimum(np.asarray(g.softening)[typ],
                         np.asarray(g.softening_max_physical)[typ] / engine.scale_factor)
        pos, mass = np.asarray(engine.pos).copy(), np.asarray(engine.mass).copy()
        a_old = np.asarray(engine.grav_acc) + np.asarray(engine.pm_acc)
        pm = next(m for m in sim.modules if isinstance(m, LongRangeGravity))
        walk, pm_s = [], []
        for _ in range(repeat):
            r = _engine.tree_gravity(pos, mass, eps, G=g.G, theta=g.opening_angle,
                                     err_tol=g.err_tol_force_acc, r_split=g.r_split,
                                     r_cut_factor=g.r_cut_factor, periodic=True,
                                     box=list(engine.params.initial_conditions.box_size),
                                     leaf_size=engine.params.tree.leaf_size, acc_old=a_old,
                                     grouped=False)
            walk.append({"tree_build_s": r["t_tree"], "moments_s": r["t_moments"],
                         "walk_s": r["t_walk"], "interactions": int(r["interactions"])})
            t0 = time.perf_counter()
            pm.solver.accelerations(pos, mass)
            pm_s.append(time.perf_counter() - t0)
        best = min(walk, key=lambda w: w["moments_s"] + w["walk_s"])
        # the same forces as the engine's (which took its a_old from a Barnes-Hut pass)
        acc_e = np.asarray(engine.grav_acc)
        rel = np.linalg.norm(r["acc"] - acc_e, axis=1) / np.linalg.norm(acc_e, axis=1)
        out["acc_vs_engine_rel_diff"] = {"median": float(np.median(rel)),
                                         "p99": float(np.quantile(rel, 0.99))}
        out.update(linking_length=self.linking_length, n_groups=int(np.count_nonzero(counts)),
                   n_groups_20=int(np.count_nonzero(counts >= 20)), largest=int(counts.max()),
                   fof_s=min(fof), fof_all_s=fof, **best, pm_s=min(pm_s), pm_all_s=pm_s,
                   walks=walk, scale_factor=float(engine.scale_factor), n=int(engine.n),
                   n_mesh=int(pm.solver.n))
        find(self, engine)

    cfg = yaml.safe_load(open(config))
    cfg.pop("Run", None)          # the resolved values are all there
    cfg["InitialConditions"].update(file=os.path.abspath(snapshot))
    cfg["TimeIntegration"]["time_begin"] = 0.0   # the snapshot's scale factor
    cfg["Restarts"] = {"enabled": False}
    cfg["Snapshots"] = {"redshifts": [0.0]}
    WindsModule.find_galaxies = measured_find
    try:
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "params.yml")
            with open(path, "w") as f:
                yaml.safe_dump(cfg, f)
            sim = Simulation(path, os.path.join(tmp, "out"), threads=threads,
                             progress_stream=open(os.devnull, "w"))
            sim.run(max_steps=1)
            tracking = sim.engine.module_diagnostics().get("tracking", {})
    finally:
        WindsModule.find_galaxies = find
    if "membership_seconds" in tracking:
        # the tracking module's accretion find of that step (one sample): the shared FoF it
        # ran, which the winds then reused, and its membership pass over the particles
        out.update(tracking_fof_s=tracking["fof_seconds"],
                   membership_s=tracking["membership_seconds"],
                   members=int(tracking["last_members"]), fof_finds=int(sim.engine.fof_finds))
    # gravity: the multipoles and the walk (the tree build is shared with the FoF, which walks
    # the engine's tree) plus the PM
    out.update(snapshot=os.path.abspath(snapshot), threads=threads,
               gravity_tree_s=out["moments_s"] + out["walk_s"])
    out["gravity_s"] = out["gravity_tree_s"] + out["pm_s"]
    out["fof_over_gravity"] = out["fof_s"] / out["gravity_s"]
    if "membership_s" in out:
        out["membership_over_gravity"] = out["membership_s"] / out["gravity_s"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[32])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--clustered", type=float, default=0.6)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--snapshot", default=None, help="a snapshot of a cosmological run")
    ap.add_argument("--config", default=None, help="that run's parameters (used_parameters.yml)")
    args = ap.parse_args()
    rows = []
    if args.snapshot:
        if not args.config:
            ap.error("--snapshot needs --config")
        for t in args.threads:
            r = run_snapshot(args.snapshot, args.config, t, args.repeat)
            rows.append(r)
            print(f"N = {r['n']:>8d} threads {t}: FoF {r['fof_s'] * 1e3:8.1f} ms, gravity "
                  f"{r['gravity_s'] * 1e3:8.1f} ms (tree moments + walk {r['gravity_tree_s'] * 1e3:.1f}, "
                  f"PM {r['pm_s'] * 1e3:.1f}; tree build {r['tree_build_s'] * 1e3:.1f}), ratio "
                  f"{r['fof_over_gravity']:.3f}; {r['n_groups_20']} groups >= 20, largest "
                  f"{r['largest']}; |a - a_engine| / |a_engine| median "
                  f"{r['acc_vs_engine_rel_diff']['median']:.1e}", flush=True)
            if "membership_s" in r:
                print(f"    accretion tracking: its FoF {r['tracking_fof_s'] * 1e3:.1f} ms (shared: "
                      f"{r['fof_finds']} find in the step), membership "
                      f"{r['membership_s'] * 1e3:.2f} ms ({r['members']} members), ratio to "
                      f"gravity {r['membership_over_gravity']:.4f}", flush=True)
    for n_side in ([] if args.snapshot else args.n):
        for t in args.threads:
            r = run(n_side, t, args.clustered, args.repeat)
            rows.append(r)
            print(f"N = {r['n']:>8d} threads {t}: FoF {r['fof_s'] * 1e3:8.1f} ms, gravity (tree) "
                  f"{r['gravity_tree_s'] * 1e3:8.1f} ms, ratio {r['fof_over_gravity']:.3f}; "
                  f"{r['n_groups_20']} groups >= 20, largest {r['largest']}", flush=True)
    if args.json:
        from bench_pm import commit, machine

        meta = {"host": platform.node(), "cpu_count": os.cpu_count(), "machine": machine(),
                "commit": commit(), "load_average": os.getloadavg(), "rows": rows}
        with open(args.json, "w") as f:
            json.dump(meta, f, indent=1)


if __name__ == "__main__":
    main()
