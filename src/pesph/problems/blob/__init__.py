"""Blob (cloud-in-wind) test (seed section 3.2, Figs. 2-3; Agertz et al. 2007): ICs, metrics, plots.

Runner contract: ``ic = make_ics(resolution, seed)``; run with ``params.yml`` to 6 Gyr with
snapshots every 0.25 Gyr; ``metrics(snap, ic["params"])`` per snapshot; then
``series_metrics(times, fractions, ic["params"], formulation=...)``; ``plot(snap, params, path)``
for the density map near tau_KH and ``plot_series(...)`` for the seed's Fig. 3.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from pesph.ics.generators import make_blob
from pesph.ics.units import GYR_IN_CODE
from pesph.problems.common import default_h, deposit_2d, metric, new_figure, save_figure

NAME = "blob"
PARAMS_FILE = Path(__file__).with_name("params.yml")

#: Expected outcome (seed section 3.2, Fig. 3): at 6 Gyr DESPH keeps more than 40 % of the cloud,
#: every PESPH variant has lost most of it (we take "mostly destroyed" as < 40 %).
EXPECTED_FINAL_FRACTION = {"density-entropy": (">", 0.4), "pressure-entropy": ("<", 0.4)}


def make_ics(resolution: float = 1.0, seed: int = 0, **kwargs) -> dict:
    """Initial conditions; see :func:`pesph.ics.generators.make_blob`."""
    return make_blob(resolution=resolution, seed=seed, **kwargs)


def cloud_mask(density: np.ndarray, u: np.ndarray, params: Mapping) -> np.ndarray:
    """Cloud particles by the seed's definition (after Agertz et al. 2007):
    rho > 0.64 rho_c(t = 0) and T < 0.9 T_amb.

    T is proportional to u at fixed mean molecular weight, so T < 0.9 T_amb is u < 0.9 u_amb.
    ``density`` is the kernel mass density (the seed uses it for all analysis).
    """
    return (np.asarray(density) > 0.64 * params["rho_cloud"]) & (
        np.asarray(u) < 0.9 * params["u_amb"])


def cloud_mass_fraction(mass: np.ndarray, density: np.ndarray, u: np.ndarray,
                        params: Mapping) -> float:
    """Cloud mass (see :func:`cloud_mask`) as a fraction of the initial cloud mass."""
    mass = np.asarray(mass, float)
    return float(mass[cloud_mask(density, u, params)].sum() / params["cloud_mass"])


def metrics(snap: Mapping, params: Mapping, time: float | None = None) -> dict:
    """Cloud mass fraction of one snapshot (seed Fig. 3 ordinate)."""
    t = float(snap["time"] if time is None else time)
    frac = cloud_mass_fraction(snap["mass"], snap["density"], snap["u"], params)
    return {"problem": NAME, "time": t, "time_Gyr": t / GYR_IN_CODE,
            "time_over_tau_KH": t / params["tau_KH"],
            "cloud_mass_fraction": metric(frac, None, None, None,
                                          "mass with rho > 0.64 rho_c(0), T < 0.9 T_amb")}


def series_metrics(times: Sequence[float], fractions: Sequence[float], params: Mapping,
                   formulation: str | None = None) -> dict:
    """Cloud-mass history: final fraction, the half-mass time, and the seed's expectation.

    Parameters
    ----------
    times, fractions : sequences
        Output times (code units) and :func:`cloud_mass_fraction` values.
    params : mapping
        ``ic["params"]``.
    formulation : str, optional
        ``"density-entropy"`` or ``"pressure-entropy"``: compares the fraction at the last time
        with :data:`EXPECTED_FINAL_FRACTION` (meaningful only if the last time is ~6 Gyr).
    """
    t = np.asarray(times, float)
    f = np.asarray(fractions, float)
    below = np.nonzero(f < 0.5)[0]
    t_half = float(t[below[0]]) if len(below) else float("nan")
    final = metric(float(f[-1]), None, None, None, f"fraction at t = {t[-1] / GYR_IN_CODE:.2f} Gyr")
    if formulation in EXPECTED_FINAL_FRACTION:
        op, ref = EXPECTED_FINAL_FRACTION[formulation]
        final["reference"] = f"{op} {ref}"
        final["passed"] = bool(f[-1] > ref if op == ">" else f[-1] < ref)
        final["note"] += f" (seed: {formulation} {op} {ref} at 6 Gyr)"
    return {"problem": NAME, "final_fraction": final,
            "half_mass_time": metric(t_half, params["tau_KH"], t_half / params["tau_KH"], None,
                                     "first time fraction < 0.5; error column = t / tau_KH")}


def plot(snap: Mapping, params: Mapping, path, box=(2000.0, 2000.0, 6000.0), n_pix: int = 200,
         time: float | None = None, label: str = ""):
    """Projected density (along y) of the region around the cloud (seed Fig. 2 style)."""
    t = float(snap["time"] if time is None else time)
    h = snap.get("h")
    h = default_h(snap["mass"], snap["density"]) if h is None else np.asarray(h)
    pos = np.asarray(snap["pos"])
    sigma = deposit_2d(pos[:, 0], pos[:, 2], snap["mass"], h, (0, box[0], 0, box[2]),
                       (n_pix, 3 * n_pix), periodic=True)
    fig, ax = new_figure(figsize=(4, 9))
    im = ax.imshow(np.log10(np.maximum(sigma / box[1], 1e-30)).T, origin="lower",
                   extent=(0, box[0], 0, box[2]), cmap="magma",
                   vmin=np.log10(params["rho_amb"]) - 0.2,
                   vmax=np.log10(params["rho_amb"]) + 0.8)
    fig.colorbar(im, ax=ax, label=r"log mean $\rho$ along y")
    ax.set_xlabel("x [kpc]")
    ax.set_ylabel("z [kpc] (wind direction)")
    ax.set_title(f"{label} t = {t / GYR_IN_CODE:.2f} Gyr")
    save_figure(fig, path)


def plot_series(runs: Mapping[str, tuple], path):
    """Cloud mass fraction vs time for several runs (seed Fig. 3).

    Parameters
    ----------
    runs : mapping
        label -> (times in code units, fractions).
    """
    fig, ax = new_figure(figsize=(6, 4))
    for label, (t, f) in runs.items():
        ax.plot(np.asarray(t) / GYR_IN_CODE, f, "-", label=label)
    ax.set_xlabel("t [Gyr]")
    ax.set_ylabel(r"$M_{cloud}(t) / M_{cloud}(0)$")
    ax.set_ylim(0, 1.1)
    ax.legend()
    save_figure(fig, path)
