"""Time and peak memory of ``pesph analyse haloes|galaxies|fof`` in memory and on spatial tiles
(docs/analysis.md, "Large snapshots"), each command a separate process measured from outside
by ``/usr/bin/time -v`` (user CPU, wall, maximum resident set size).

Usage::

    PYTHONPATH=src python benchmarks/bench_tiles.py SNAPSHOT [SNAPSHOT...] \\
        --what haloes galaxies --max-memory 2000 64 16 --json results.json

Large snapshots come from ``benchmarks/tile_snapshot.py SRC OUT --factor 2|4`` (a 2x32^3 box
repeated 2^3 or 4^3 times). For every run the catalogue's tiles per side are read back, and the
catalogues of one snapshot are compared with those of the first bound given (the largest,
normally the in-memory one): the number of haloes and galaxies and the largest relative
difference of their masses.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile

import numpy as np


def run(cmd, env) -> dict:
    p = subprocess.run(["/usr/bin/time", "-v"] + cmd, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    out = {}
    for key, pat in (("user_s", r"User time \(seconds\): ([\d.]+)"),
                     ("system_s", r"System time \(seconds\): ([\d.]+)"),
                     ("max_rss_mib", r"Maximum resident set size \(kbytes\): (\d+)"),
                     ("wall", r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)")):
        m = re.search(pat, p.stderr)
        out[key] = m.group(1) if m else None
    parts = [float(x) for x in out["wall"].split(":")]
    out["wall_s"] = sum(v * 60 ** i for i, v in enumerate(reversed(parts)))
    out["max_rss_mib"] = int(out["max_rss_mib"]) / 1024
    out["user_s"], out["system_s"] = float(out["user_s"]), float(out["system_s"])
    del out["wall"]
    return out


def catalogue_summary(path) -> dict:
    from pesph.analysis.catalogue import read_catalogue

    c = read_catalogue(path)
    res = {"haloes": int(len(c["Haloes"]["MVir"])), "tiles_fof": c["Haloes"]["attrs"].get("tiles_fof", 1),
           "tiles_so": c["Haloes"]["attrs"].get("tiles_so", 1), "mvir": c["Haloes"]["MVir"]}
    if c.get("Galaxies") is not None:
        res["galaxies"] = int(len(c["Galaxies"]["MStars"]))
        res["mstars"] = c["Galaxies"]["MStars"]
        res["tiles_galaxies"] = c["Galaxies"]["attrs"].get("tiles", 1)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("snapshots", nargs="+")
    ap.add_argument("--what", nargs="+", default=["haloes", "galaxies"],
                    choices=["haloes", "galaxies", "fof"])
    ap.add_argument("--max-memory", nargs="+", type=float, default=[2000.0, 64.0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-tiles-") as tmp:
        for snap in args.snapshots:
            ref = {}
            for what in args.what:
                for mm in args.max_memory:
                    out = os.path.join(tmp, f"{what}_{mm:g}" + (".hdf5" if what != "fof" else ""))
                    cmd = [sys.executable, "-m", "pesph.cli", "analyse", what, snap, "--output", out,
                           "--max-memory", f"{mm:g}"]
                    if what != "fof":
                        cmd.append("--overwrite")
                    r = run(cmd, env)
                    r.update(snapshot=snap, what=what, max_memory_mb=mm)
                    if what != "fof":
                        s = catalogue_summary(out)
                        if what not in ref:
                            ref[what] = s
                        base = ref[what]
                        r.update({k: int(s[k]) for k in ("haloes", "tiles_fof", "tiles_so",
                                                         "galaxies", "tiles_galaxies") if k in s})
                        for key in ("mvir", "mstars"):
                            if key in s and len(s[key]) == len(base[key]) and len(s[key]):
                                r[f"max_rel_diff_{key}"] = float(np.max(
                                    np.abs(s[key] - base[key]) / np.maximum(np.abs(base[key]), 1e-300)))
                    else:
                        d = json.load(open(out + ".json"))
                        r["groups"] = d["n_groups"]
                    rows.append(r)
                    print(json.dumps(r), flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    print("\n| command | snapshot | --max-memory | tiles | user | wall | peak RSS |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        tiles = (f"{r.get('tiles_fof', 1)}^3 / {r.get('tiles_so', 1)}^3"
                 + (f" / {r['tiles_galaxies']}^3" if "tiles_galaxies" in r else "")) \
            if r["what"] != "fof" else "-"
        print(f"| {r['what']} | {os.path.basename(r['snapshot'])} | {r['max_memory_mb']:g} | {tiles} | "
              f"{r['user_s']:.1f} s | {r['wall_s']:.0f} s | {r['max_rss_mib']:.0f} MiB |")


if __name__ == "__main__":
    main()
