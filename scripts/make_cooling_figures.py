"""Make the cooling-curve figures of docs/cooling.md (docs/figures/cooling_*.png).

Usage: ``PYTHONPATH=src python scripts/make_cooling_figures.py [--outdir docs/figures]``

Panels (n_H = 1e-3 cm^-3 unless stated; "solar" is each table's own Z_sun):
primordial without UVB; primordial + HM12 at z = 0 and z = 3; + CIE metals (SD93) and
+ photoionised metals (CLOUDY/HM12) at solar metallicity, z = 0; and one comparison figure.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pesph.cooling import CoolingConfig, CoolingModel
from pesph.cooling.cli import plot_curve

NH = 1e-3


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--outdir", default="docs/figures")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    T = np.logspace(3, 8.5, 500)
    cases = [
        ("cooling_primordial_noUVB.png", dict(uvb="none"), 0.0, 0.0),
        ("cooling_primordial_hm12_z0.png", dict(uvb="hm12"), 0.0, 0.0),
        ("cooling_primordial_hm12_z3.png", dict(uvb="hm12"), 3.0, 0.0),
        ("cooling_cie_metals_hm12_z0.png", dict(uvb="hm12", metals="cie"), 0.0, 0.0189),
        ("cooling_photoionised_metals_hm12_z0.png", dict(uvb="hm12", metals="photoionised"),
         0.0, 0.01295),
    ]
    models = {}
    for name, cfg, z, Z in cases:
        m = models.setdefault(tuple(sorted(cfg.items())), CoolingModel(CoolingConfig(**cfg)))
        plot_curve(m, NH, z, Z, T, out / name)
        T_eq = float(m.equilibrium_temperature(NH, z, Z))
        print(f"{name}: T_eq = {T_eq:.4g} K")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for (name, cfg, z, Z), col in zip(cases, ["k", "C0", "C1", "C2", "C3"]):
        m = models[tuple(sorted(cfg.items()))]
        L = m.rates(NH, T, z, Z=Z).Lambda_net
        lab = f"{cfg.get('uvb')}, {cfg.get('metals', 'none')} metals, z={z:g}, Z={Z:g}"
        ax.loglog(T, np.where(L > 0, L, np.nan), "-", color=col, label=lab)
        ax.loglog(T, np.where(L < 0, -L, np.nan), "--", color=col)
    ax.set_xlabel("T [K]")
    ax.set_ylabel(r"$|\Lambda_{\rm net}| / n_{\rm H}^2$ [erg cm$^3$ s$^{-1}$] (dashed: heating)")
    ax.set_title(f"net cooling, n_H = {NH:g} cm$^{{-3}}$")
    ax.set_ylim(1e-25, 3e-21)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "cooling_comparison.png", dpi=110)
    print("wrote", out / "cooling_comparison.png")


if __name__ == "__main__":
    main()
