"""Make docs/figures/cooling_box.png: a cooling box in the engine vs an independent integration.

Usage: ``PYTHONPATH=src python scripts/make_cooling_box_figure.py [--out PNG]``
(default ``docs/figures/cooling_box.png``)

A static, uniform periodic box (8^3 particles on a lattice, 2.7 kpc, n_H = 0.1 cm^-3, T = 1e6 K,
HM12 background at z = 0, no metals) is stepped by the engine with the cooling hook
(pesph.cooling.coupling.CoolingHook) for DESPH (cubic kernel) and PESPH (quintic kernel), at
Courant factors 0.2 and 0.05. The mean specific energy at the kernel density after each step is
compared with scipy's Radau integration of du/dt = -Lambda_net(u, rho)/rho at the engine's mean
kernel density (the same module rates). Prints the measured deviations.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pesph import _engine
from pesph.cooling import CoolingConfig, CoolingModel
from pesph.cooling.validation import DENSITY_CGS as DU
from pesph.cooling.validation import TIME_S as TU
from pesph.cooling.validation import U_CGS as EU
from pesph.cooling.validation import cooling_box, reference_u

NH, T0, L, N_SIDE, T_END = 0.1, 1.0e6, 2.7, 8, 0.04


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/figures/cooling_box.png")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _engine.set_num_threads(1)
    model = CoolingModel(CoolingConfig(uvb="hm12"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, (form, kernel, label) in zip(axes, [("density-entropy", "cubic", "DESPH, cubic"),
                                                ("pressure-entropy", "quintic",
                                                 "PESPH, quintic")], strict=True):
        ref = None
        for courant, style in ((0.2, "o"), (0.05, ".")):
            t, u, rho, _, _ = cooling_box(model, form, kernel, nH=NH, T0=T0, box=L,
                                          n_side=N_SIDE, t_end=T_END, courant=courant)
            if ref is None:
                ref = reference_u(model, rho, u[0], T_END)
                tt = np.linspace(0.0, T_END, 4001)
                T_ref = model.temperature(ref(tt) * EU, rho * DU, 0.0)
                ax.plot(tt * TU / 3.15576e13, T_ref, "k-", lw=1.5,
                        label="independent integration")
            T = model.temperature(u * EU, rho * DU, 0.0)
            ax.plot(t * TU / 3.15576e13, T, style, ms=4, label=f"engine, Courant {courant}")
            t_lag = np.concatenate([[0.0], t[1:] - 0.5 * np.diff(t)])
            err = np.abs(u / ref(t_lag) - 1)
            T_eq = float(model.equilibrium_temperature(model.nH_from_rho(rho * DU), 0.0))
            print(f"{label}, Courant {courant}: {len(t) - 1} steps; |u/u_ref(t - dt/2) - 1| max "
                  f"{err[u > 0.5 * u[0]].max():.4f} (u > u0/2), "
                  f"{err[u > 0.2 * u[0]].max():.4f} (u > u0/5); T_end {T[-1]:.0f} K, "
                  f"T_eq {T_eq:.0f} K, T_min {T.min():.0f} K")
        ax.set_yscale("log")
        ax.set_xlabel("t [Myr]")
        ax.set_title(f"{label}: n_H = {NH} cm$^{{-3}}$, HM12 z = 0")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("T [K] (mean u at the kernel density)")
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
