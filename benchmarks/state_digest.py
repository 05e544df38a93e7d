"""Digest of the engine's state after a few steps of several small set-ups: to check that a change
which only moves data (storage, packing, scratch) leaves every result bit for bit as it was.

Run it with each build (the engine module on PYTHONPATH) and compare the two JSON files:

    PYTHONPATH=src .venv/bin/python benchmarks/state_digest.py --out A.json   # one build
    PYTHONPATH=src .venv/bin/python benchmarks/state_digest.py --out B.json   # the other
    PYTHONPATH=src .venv/bin/python benchmarks/state_digest.py --compare A.json B.json

Each set-up records a SHA-256 of every array the Python API exposes (positions, velocities,
accelerations, entropy, u, density, h, pressure, ...) after its steps, in float64 (arrays a build
stores in single precision are compared as such, and reported separately). Set-ups: PESPH
quintic with MM97 + Balsara (the `pesph` preset's numerics), DESPH cubic-32 constant viscosity,
PESPH CD10 with conduction, a gas + dark-matter box with gravity, and a PESPH box with
individual time-steps whose particles are hit between steps (set_u, then wake: the
feedback path).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1] / "tests"

FIELDS = ("pos", "vel", "acc", "mass", "entropy", "u", "density", "pressure", "pressure_density",
          "h", "alpha", "balsara", "div_v", "curl_v", "v_sig", "sound_speed", "gradh_q",
          "volume_weight", "dAdt", "timebin", "grav_acc", "dE_dA", "n_eff")


def _digest(e) -> dict:
    out = {}
    order = np.argsort(np.asarray(e.ids))
    for name in FIELDS:
        a = np.asarray(getattr(e, name))
        if a.size == 0:
            continue
        a = a[order] if len(a) == len(order) else a
        out[name] = {"dtype": str(a.dtype), "sha256": hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest(),
                     "f32": hashlib.sha256(np.ascontiguousarray(a.astype(np.float32)).tobytes()).hexdigest()
                     if a.dtype.kind == "f" else None}
    out["conserved"] = {k: repr(v) for k, v in e.conserved().items()}
    return out


def _box(formulation, kernel, n_ngb, n=12, **kw):
    from engine_helpers import engine, lattice, params

    pos = lattice(n, jitter=0.3, seed=3)
    rng = np.random.default_rng(5)
    vel = 0.1 * rng.normal(size=pos.shape)
    u = 1.0 + 0.5 * (np.linalg.norm(pos - 0.5, axis=1) < 0.2)
    return engine(params(formulation, kernel, n_ngb, **kw), pos, vel, u=u)


def setups():
    sys.path.insert(0, str(TESTS))
    from engine_helpers import lattice, params

    def pesph():
        e = _box("pressure-entropy", "quintic", 84, scheme="mm97", balsara=True, alpha_min=0.1)
        for _ in range(4):
            e.step()
        return e

    def desph():
        e = _box("density-entropy", "cubic", 32, scheme="constant", alpha=1.0)
        for _ in range(4):
            e.step()
        return e

    def cd10_conduction():
        e = _box("pressure-entropy", "quintic", 84, scheme="cd10", Conduction={"enabled": True})
        for _ in range(4):
            e.step()
        return e

    def gravity_dm():
        gas = lattice(8, jitter=0.2, seed=1)
        dm = (lattice(8, jitter=0.2, seed=2) + 0.5 / 8) % 1.0
        pos = np.concatenate([gas, dm])
        n = len(pos)
        p = params("pressure-entropy", "quintic", 64, periodic=False)
        p.gravity.enabled, p.gravity.G = True, 1.0
        p.gravity.softening = [0.02] * 6
        from pesph import _engine
        e = _engine.Engine(p, np.ascontiguousarray(pos), np.zeros((n, 3)), np.full(n, 1.0 / n),
                           np.ones(n), np.zeros(n), np.arange(n, dtype=np.uint64),
                           np.r_[np.zeros(len(gas)), np.ones(len(dm))].astype(np.uint8))
        for _ in range(3):
            e.step()
        return e

    def feedback_wake():
        e = _box("pressure-entropy", "quintic", 84, scheme="mm97", balsara=True, limiter=True,
                 dt_max=0.05)
        for k in range(5):
            e.step()
            hit = np.arange(3 * k, 3 * k + 3, dtype=np.uint32)
            e.set_u(hit, 5.0 * np.asarray(e.u)[hit])
            e.wake(hit)
        for _ in range(3):
            e.step()
        return e

    return {"pesph": pesph, "desph": desph, "cd10_conduction": cd10_conduction,
            "gravity_dm": gravity_dm, "feedback_wake": feedback_wake}


def compare(a_path: str, b_path: str) -> int:
    a, b = json.loads(Path(a_path).read_text()), json.loads(Path(b_path).read_text())
    bad = 0
    for setup in a:
        for name, da in a[setup].items():
            db = b[setup].get(name)
            if name == "conserved":
                same = da == db
                kind = "identical" if same else "DIFFERENT"
            elif db is None:
                same, kind = False, "missing in B"
            elif da["dtype"] != db["dtype"]:
                same = da["f32"] == db["f32"]
                kind = f"{da['dtype']} -> {db['dtype']}: " + ("identical in float32" if same else "DIFFERENT")
            else:
                same = da["sha256"] == db["sha256"]
                kind = "identical" if same else "DIFFERENT"
            bad += not same
            if not same or "->" in kind:
                print(f"{setup:16s} {name:18s} {kind}")
    print("all identical" if bad == 0 else f"{bad} arrays differ")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", help="JSON file for the digests of this build")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two digest files")
    args = ap.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    result = {name: _digest(make()) for name, make in setups().items()}
    text = json.dumps(result, indent=1)
    if args.out:
        Path(args.out).write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
