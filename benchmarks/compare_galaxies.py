"""Compare two SKID-style galaxy catalogues of one snapshot: the galaxies matched by shared
members, their stellar and member-gas masses, and the unmatched ones.

Usage::

    PYTHONPATH=src python benchmarks/compare_galaxies.py SNAPSHOT [--reference OLD.npz]
        [--save NEW.npz] [--theta 0.5] [--fraction 0.1]

Finds the galaxies of SNAPSHOT with ``pesph.analysis.galaxies.find_galaxies`` (timed, with the
peak RSS of the process), optionally saves them (members' particle IDs and masses) and compares
them with a reference saved the same way (e.g. by another version or other parameters).
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np


def members_ids(snap, cat):
    """Per galaxy: the set of member IDs (gas IDs, star IDs offset to keep kinds apart)."""
    off = int(max(snap.gas.ids.max(initial=0), snap.stars.ids.max(initial=0))) + 1
    return [set(snap.gas.ids[m["gas"]].tolist()) | set((snap.stars.ids[m["stars"]] + off).tolist())
            for m in cat.members]


def save(path, snap, cat):
    ids = members_ids(snap, cat)
    np.savez(path, mstars=cat["MStars"], mgas=cat["MGas"], n=np.array([len(s) for s in ids]),
             ids=np.concatenate([np.fromiter(s, np.int64) for s in ids]) if ids else np.zeros(0, np.int64))


def load(path):
    d = np.load(path)
    ids, start = [], 0
    for n in d["n"]:
        ids.append(set(d["ids"][start:start + n].tolist()))
        start += n
    return d["mstars"], d["mgas"], ids


def compare(ref, new):
    """Match each reference galaxy with the new one sharing most members; print the statistics."""
    ms0, mg0, id0 = ref
    ms1, mg1, id1 = new
    owner = {}
    for j, s in enumerate(id1):
        for i in s:
            owner[i] = j
    ratios, missing = [], []
    for i, s in enumerate(id0):
        cnt = {}
        for p in s:
            if p in owner:
                cnt[owner[p]] = cnt.get(owner[p], 0) + 1
        if not cnt:
            missing.append(i)
            continue
        j = max(cnt, key=cnt.get)
        ratios.append(((ms1[j] + mg1[j]) / (ms0[i] + mg0[i]), ms1[j] / ms0[i] if ms0[i] > 0 else np.nan,
                       len(s & id1[j]) / len(s | id1[j]), ms0[i] + mg0[i]))
    r = np.array(ratios)
    print(f"reference {len(id0)} galaxies, new {len(id1)}; unmatched reference galaxies: {len(missing)}"
          + (f" (baryon masses {np.round(ms0[missing] + mg0[missing], -6).tolist()})" if missing else ""))
    if len(r):
        for name, col in (("M*+Mgas new/ref", 0), ("M* new/ref", 1), ("member Jaccard", 2)):
            v = r[:, col][np.isfinite(r[:, col])]
            print(f"  {name:16s} median {np.median(v):.4f}  min {v.min():.4f}  max {v.max():.4f}  "
                  f"mass-weighted {np.average(v, weights=r[np.isfinite(r[:, col]), 3]):.4f}")
    print(f"  total M* ref {ms0.sum():.4e}  new {ms1.sum():.4e}  ratio {ms1.sum() / ms0.sum():.5f}")
    print(f"  total M*+Mgas ref {(ms0 + mg0).sum():.4e}  new {(ms1 + mg1).sum():.4e}  "
          f"ratio {(ms1 + mg1).sum() / (ms0 + mg0).sum():.5f}")


def main() -> None:
    from pesph.analysis.galaxies import find_galaxies
    from pesph.analysis.snapshot_data import load_snapshot

    ap = argparse.ArgumentParser()
    ap.add_argument("snapshot")
    ap.add_argument("--reference")
    ap.add_argument("--save")
    ap.add_argument("--theta", type=float, default=0.5)
    ap.add_argument("--fraction", type=float, default=0.1)
    args = ap.parse_args()
    snap = load_snapshot(args.snapshot)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t = time.perf_counter()
    cat = find_galaxies(snap, theta=args.theta, unbind_fraction=args.fraction)
    dt = time.perf_counter() - t
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    n = len(snap.gas) + len(snap.dm) + len(snap.stars)
    print(f"{args.snapshot}: {n} particles, {len(cat)} galaxies ({cat.attrs.get('n_groups_before_unbinding')} groups) "
          f"in {dt:.2f} s, peak RSS {rss0:.0f} MiB after reading, {rss:.0f} MiB after the finder, theta {args.theta}, fraction {args.fraction}, "
          f"{cat.attrs.get('potential_evaluations')} potential evaluations")
    if args.save:
        save(args.save, snap, cat)
    if args.reference:
        ids = members_ids(snap, cat)
        compare(load(args.reference), (cat["MStars"], cat["MGas"], ids))


if __name__ == "__main__":
    main()
