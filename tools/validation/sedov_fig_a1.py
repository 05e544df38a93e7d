"""The Sedov-Taylor runs of Huang et al. 2019 Appendix A (Fig. A1), plus two the paper does not show.

Each variant is the problem's parameter file (``pesph.problems.sedov``: 6 kpc box, 64^3 lattice at
resolution 1, Courant 0.05, limiter on, to 50 Myr) with the overrides below. The six Fig. A1
panels, in the paper's order:

==================  ================================================================================
``desph-quintic``   DESPH, quintic-128, CD10 (alpha_max 1.5) + artificial conduction   (top left)
``desph-cubic``     the same with the cubic spline and 32 neighbours                    (top right)
``pesph-fiducial``  PESPH-CD10-AC, the paper's fiducial numerics                         (middle left)
``pesph-noac``      the fiducial without artificial conduction                          (middle right)
``pesph-amax2``     the fiducial with alpha_max = 2.0                                   (bottom left)
``pesph-mm97``      the fiducial with the MM97 switch, alpha from alpha_min = 0.2       (bottom right)
==================  ================================================================================

and ``pesph-nolimiter`` (the fiducial without the Durier & Dalla Vecchia 2012 limiter) and
``preset-pesph`` (the ``pesph`` preset as it is: MM97 from alpha_min 0.1, no conduction).

Usage::

    python tools/validation/sedov_fig_a1.py run VARIANT [--resolution 1] [--runs DIR] [--threads N]
    python tools/validation/sedov_fig_a1.py figure [--runs DIR] [--out docs/figures/problems]

``run`` writes ``DIR/VARIANT`` (the runner's outputs and ``metrics.json``); ``figure`` draws the six
panels at 50 Myr as Fig. A1 (overdensity of every particle against radius, the similarity solution)
and writes ``sedov_fig_a1.json`` with the metrics of every variant that has run.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile

import yaml

FIDUCIAL = {"Hydro": {"preset": "pesph-cd10-ac"}}
#: Overrides on top of the problem's params.yml (whose Hydro preset is pesph-cd10-ac).
VARIANTS: dict[str, dict] = {
    "desph-quintic": {"Hydro": {"preset": "pesph-cd10-ac", "formulation": "density-entropy"}},
    "desph-cubic": {"Hydro": {"preset": "pesph-cd10-ac", "formulation": "density-entropy"},
                    "Kernel": {"name": "cubic", "n_ngb": 32.0}},
    "pesph-fiducial": FIDUCIAL,
    "pesph-noac": {**FIDUCIAL, "Conduction": {"enabled": False}},
    "pesph-amax2": {**FIDUCIAL, "Viscosity": {"alpha_max": 2.0}},
    "pesph-mm97": {**FIDUCIAL, "Viscosity": {"scheme": "mm97", "alpha_min": 0.2,
                                             "decay_length": 3.73, "source": 2.0,
                                             "balsara": True}},
    "pesph-nolimiter": {**FIDUCIAL, "TimeIntegration": {"limiter": False}},
    "preset-pesph": {"Hydro": {"preset": "pesph"}},
}
PANELS = ["desph-quintic", "desph-cubic", "pesph-fiducial", "pesph-noac", "pesph-amax2",
          "pesph-mm97"]
TITLES = {
    "desph-quintic": "DESPH, quintic-128, CD10 + AC",
    "desph-cubic": "DESPH, cubic-32, CD10 + AC",
    "pesph-fiducial": "PESPH fiducial (CD10 + AC)",
    "pesph-noac": "PESPH, no conduction",
    "pesph-amax2": r"PESPH, $\alpha_{\max}$ = 2.0",
    "pesph-mm97": r"PESPH, MM97 from $\alpha_{\min}$ = 0.2",
    "pesph-nolimiter": "PESPH fiducial, no limiter",
    "preset-pesph": "preset pesph (MM97, no AC)",
}


def merged_params(variant: str) -> dict:
    """The problem's parameter mapping with the variant's overrides applied section by section."""
    from pesph.problems import get_problem
    from pesph.config.loader import read_yaml

    data = copy.deepcopy(read_yaml(get_problem("sedov").PARAMS_FILE))
    for section, keys in VARIANTS[variant].items():
        body = dict(data.get(section) or {})
        body.update(keys)
        data[section] = body
    return data


def cmd_run(a) -> int:
    from pesph.problems.runner import run_problem

    out = os.path.join(a.runs, a.variant)
    with tempfile.NamedTemporaryFile("w", suffix=".yml", delete=False) as fh:
        yaml.safe_dump(merged_params(a.variant), fh, sort_keys=False)
        params = fh.name
    try:
        m = run_problem("sedov", params=params, resolution=a.resolution, output=out,
                        threads=a.threads, overwrite=a.overwrite, figures=True)
    finally:
        os.unlink(params)
    f = m["final"]
    print(f"{a.variant}: {m['n_particles']} particles, {m['steps']} steps, "
          f"{m['wall_seconds']:.0f} s; dE/E {f['energy']['error']:+.4f}, "
          f"R_front/R_s - 1 {f['shock_front_radius']['error']}, "
          f"R_peak/R_s - 1 {f['shock_radius']['error']:+.4f}")
    return 0


def cmd_figure(a) -> int:
    import numpy as np

    from pesph.problems.runner import read_snapshot
    from pesph.problems import sedov
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = {}
    fig, axes = plt.subplots(3, 2, figsize=(9, 10), sharex=True, sharey=True)
    extras = [v for v in VARIANTS if v not in PANELS
              and os.path.exists(os.path.join(a.runs, v, "metrics.json"))]
    fig_x, axes_x = (plt.subplots(1, len(extras), figsize=(4.5 * len(extras), 3.8), sharex=True,
                                  sharey=True,
                                  squeeze=False) if extras else (None, None))
    step = 1

    def draw(ax, variant, d, m):
        """Overdensity of (a sample of) every particle at the last output and the similarity
        solution (Sedov 1959, pesph.problems.sedov.reference)."""
        nonlocal step
        snaps = sorted(p for p in os.listdir(d) if p.startswith("sedov_") and p.endswith(".hdf5"))
        snap = read_snapshot(os.path.join(d, snaps[-1]))
        params = m["ic_params"]
        r = sedov.radii(snap, params, np.full(3, 6.0))
        rho = np.asarray(snap["density"], float) / params["rho0"]
        step = max(1, len(r) // 20000)
        ax.plot(r[::step], rho[::step], ".", ms=1.0, color="tab:red")
        t = float(snap["time"])
        rr = np.linspace(0.0, 3.0, 1500)
        ref = sedov.reference(rr, t, params)
        ax.plot(rr, ref["rho"] / params["rho0"], "-", color="tab:blue", lw=1.2)
        last = summary[variant]["by_time"][-1] if summary[variant]["by_time"] else {}
        ax.set_title(TITLES[variant], fontsize=9)
        if last:
            ax.text(0.03, 0.95, f"dE/E {last['energy']:+.2%}\n"
                    f"front {last['shock_front_radius']:+.1%}, peak {last['shock_radius']:+.1%}",
                    transform=ax.transAxes, va="top", fontsize=8)
        ax.set_xlabel("r [kpc]")

    for variant in VARIANTS:
        d = os.path.join(a.runs, variant)
        mpath = os.path.join(d, "metrics.json")
        if not os.path.exists(mpath):
            continue
        with open(mpath) as fh:
            m = json.load(fh)
        summary[variant] = {
            "title": TITLES[variant], "n_particles": m["n_particles"], "steps": m["steps"],
            "wall_seconds": m["wall_seconds"], "threads": m.get("threads"),
            "scheme_detail": m.get("scheme_detail"),
            "by_time": [{"time": s["time"], **{k: s[k]["error"] for k in
                                               ("shock_radius", "shock_front_radius", "energy")},
                         "peak_density": s["peak_density"]["value"],
                         "l1_density": s["l1_density"]["value"]}
                        for s in m.get("snapshots", [])],
        }
        if variant in PANELS:
            draw(axes.flat[PANELS.index(variant)], variant, d, m)
        else:
            draw(axes_x[0, extras.index(variant)], variant, d, m)
    for ax in axes[:-1].flat:
        ax.set_xlabel("")
    for ax in axes[:, 0]:
        ax.set_ylabel(r"$\rho / \rho_0$")
    axes[0, 0].set_xlim(0, 2.6)
    axes[0, 0].set_ylim(0, 4.5)
    fig.suptitle("Sedov-Taylor at 50 Myr (Huang et al. 2019 Fig. A1 layout; 1 in "
                 f"{step} particles)", fontsize=10)
    fig.tight_layout()
    os.makedirs(a.out, exist_ok=True)
    png = os.path.join(a.out, "sedov_fig_a1.png")
    fig.savefig(png, dpi=110)
    if extras:
        axes_x[0, 0].set_ylabel(r"$\rho / \rho_0$")
        axes_x[0, 0].set_xlim(0, 2.6)
        axes_x[0, 0].set_ylim(0, 4.5)
        fig_x.suptitle("Sedov-Taylor at 50 Myr, variants outside Fig. A1", fontsize=10)
        fig_x.tight_layout()
        fig_x.savefig(os.path.join(a.out, "sedov_fig_a1_extra.png"), dpi=110)
    with open(os.path.join(a.out, "sedov_fig_a1.json"), "w") as fh:
        json.dump(summary, fh, indent=1)
    print(f"wrote {png} and sedov_fig_a1.json ({len(summary)} variants)")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("variant", choices=list(VARIANTS))
    r.add_argument("--resolution", type=float, default=1.0)
    r.add_argument("--runs", default="runs/sedov_fig_a1")
    r.add_argument("--threads", type=int, default=None)
    r.add_argument("--overwrite", action="store_true")
    f = sub.add_parser("figure")
    f.add_argument("--runs", default="runs/sedov_fig_a1")
    f.add_argument("--out", default="docs/figures/problems")
    a = p.parse_args(argv)
    return cmd_run(a) if a.cmd == "run" else cmd_figure(a)


if __name__ == "__main__":
    sys.exit(main())
