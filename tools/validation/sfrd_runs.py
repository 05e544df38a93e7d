"""Cosmic SFR density and stellar mass of star-forming runs from their snapshots and statistics.

    python tools/validation/sfrd_runs.py RUN [RUN...] --out FIGURE.png [--numbers OLD.json]

SFRD: the sum of the gas StarFormationRate of each snapshot over the comoving volume; stellar
mass density: statistics.csv ``stellar_mass`` (every step) over the volume; both against Madau &
Dickinson (2014) eq. 15 (x 0.63 for the Chabrier IMF of Huang et al. 2019). Runs are labelled by
their directory name. Writes FIGURE.png and FIGURE.json (the numbers). The SO-halo split and the
catalogue-based figures are ``pesph figures sfrd`` / ``pesph figures all``.
``--numbers OLD.json``: also plot the runs recorded in the FIGURE.json of an earlier call (runs
whose outputs are no longer at hand), before the RUN directories.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import sys

import h5py
import numpy as np


def _scalar(x) -> float:
    return float(np.ravel(x)[0])


def run_numbers(run: str) -> dict:
    out = {"z": [], "sfrd": []}
    for s in sorted(glob.glob(os.path.join(run, "snapshot_*.hdf5"))):
        with h5py.File(s, "r") as f:
            hd = f["Header"].attrs
            a, box, h = _scalar(hd["Time"]), _scalar(hd["BoxSize"]), _scalar(hd["HubbleParam"])
            # statistics.csv is in the engine's units (InternalCodeUnits), Msun here
            unit_mass = _scalar(f["InternalCodeUnits"].attrs["Unit mass in cgs (U_M)"]) / 1.98841e33
            g = f["PartType0"]
            if "StarFormationRate" not in g:
                continue
            vol = (box / 1e3 / h) ** 3  # comoving Mpc^3 (BoxSize in kpc/h)
            out["z"].append(1.0 / a - 1.0)
            out["sfrd"].append(float(g["StarFormationRate"][:].sum() / vol))
    rows = list(csv.DictReader(open(os.path.join(run, "statistics.csv"))))
    a = np.array([float(r["time"]) for r in rows])
    ms = np.array([float(r.get("stellar_mass") or 0.0) for r in rows])
    out["stats_z"] = (1.0 / a[::20] - 1.0).tolist()
    out["stellar_mass_density"] = (ms[::20] * unit_mass / vol).tolist()  # Msun / Mpc^3
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="*")
    p.add_argument("--out", required=True)
    p.add_argument("--numbers", help="FIGURE.json of an earlier call: its runs are plotted too")
    a = p.parse_args(argv)
    if not a.runs and not a.numbers:
        p.error("give run directories or --numbers")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {}
    if a.numbers:
        with open(a.numbers) as fh:
            data.update(json.load(fh))
    data.update({os.path.basename(os.path.normpath(r)): run_numbers(r) for r in a.runs})
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    zz = np.linspace(0.0, 8.0, 200)
    md = 0.63 * 0.015 * (1 + zz) ** 2.7 / (1 + ((1 + zz) / 2.9) ** 5.6)
    ax1.plot(1 + zz, md, "k--", lw=0.8, label="Madau & Dickinson 2014 (x 0.63)")
    for k, (label, d) in enumerate(data.items()):
        ax1.plot(1 + np.array(d["z"]), d["sfrd"], "o-", ms=3, color=f"C{k}", label=label)
        ax2.plot(1 + np.array(d["stats_z"]), d["stellar_mass_density"], "-", color=f"C{k}",
                 label=label)
    from matplotlib.ticker import NullFormatter

    for ax in (ax1, ax2):
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())  # no crowded labels between decades
        ax.set_yscale("log")
        ax.set_xlabel("1 + z")
        ax.legend(fontsize=8)
    ax1.set_ylabel(r"SFRD [M$_\odot$ yr$^{-1}$ Mpc$^{-3}$]")
    ax2.set_ylabel(r"$\rho_*$ [M$_\odot$ Mpc$^{-3}$]")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    with open(os.path.splitext(a.out)[0] + ".json", "w") as fh:
        json.dump(data, fh, indent=1)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
