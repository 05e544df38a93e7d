"""Kelvin-Helmholtz instability (Huang et al. 2019 section 3.1, Fig. 1; validation.md).

ICs, metrics, plots.

Runner contract: ``ic = make_ics(resolution, seed)``; run with ``params.yml`` to 2 tau_KH with
snapshots every 0.1 tau_KH; for each snapshot ``metrics(snap, ic["params"])``; then
``series_metrics(times, amplitudes, ic["params"])`` on the collected ``mode_amplitude`` values;
``plot(snap, ic["params"], path)`` at tau_KH and 2 tau_KH (Huang et al. 2019 Fig. 1).

Linear theory (Chandrasekhar 1961, section 101, incompressible vortex sheet): a mode of wavenumber
k = 2 pi / lambda grows as exp(sigma t) with sigma = k v sqrt(rho_1 rho_2) / (rho_1 + rho_2) for
relative velocity v; Huang et al. 2019's tau_KH (eq. 23) is 2 pi / sigma. The linear
eigenfunction of the normal velocity decays away from the interface as exp(-k |d|).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from pesph.ics.generators import make_kelvin_helmholtz
from pesph.ics.units import GYR_IN_CODE
from pesph.problems.common import (default_h, deposit_2d, judge_at, metric, new_figure,
                                   save_figure)

log = logging.getLogger("pesph")

NAME = "kelvin_helmholtz"
PARAMS_FILE = Path(__file__).with_name("params.yml")

#: Provisional thresholds: fitted linear growth rate within 30 % of linear theory (SPH with a
#: smooth, finite-thickness interface grows somewhat slower than a vortex sheet).
TOLERANCES = {"growth_rate": 0.3}

#: The growth-rate tolerance is meant for the published resolution: at reduced resolution the
#: 128 kpc wavelength spans few particle spacings and the interface is smoothed over ~H, which
#: slows the growth by more than the tolerance (docs/validation.md).
MIN_RESOLUTION = {"growth_rate": 1.0}

#: Huang et al. 2019's slab: 8 kpc thick at resolution 1, i.e. ~10 dense / ~8 light particle
#: layers, 2.5 kernel radii H of a 128-neighbour quintic kernel in the light layer.
PUBLISHED_THICKNESS = 8.0


def slab_thickness(resolution: float) -> float:
    """Slab thickness (kpc) that keeps the published number of particle layers.

    The problem is 2D and the thickness is not physical, but a slab thinner than ~2 H distorts
    the kernel sums and the instability damps out. Below resolution 1 the slab is thickened to
    8 kpc x resolution^(-1/3) (the same ~8 light-layer spacings as at resolution 1); at and above
    resolution 1 it is the published 8 kpc.
    """
    return PUBLISHED_THICKNESS * max(1.0, float(resolution) ** (-1.0 / 3.0))


def make_ics(resolution: float = 1.0, seed: int = 0, **kwargs) -> dict:
    """Initial conditions; see :func:`pesph.ics.generators.make_kelvin_helmholtz`.

    Without an explicit ``thickness`` the slab is :func:`slab_thickness` thick (thickened below
    resolution 1, with a log message). ``resolution`` keeps its meaning per unit of slab
    thickness: the particle spacing is that of the published set-up times resolution^(-1/3), so a
    thickened slab holds more than resolution x 7.4e5 particles. ``ic["params"]`` records
    ``resolution``, ``thickness`` and ``thickened``.
    """
    thickened = "thickness" not in kwargs and slab_thickness(resolution) > PUBLISHED_THICKNESS
    kwargs.setdefault("thickness", slab_thickness(resolution))
    ic = make_kelvin_helmholtz(resolution=resolution, seed=seed, **kwargs)
    if thickened:
        log.info("kelvin_helmholtz: at resolution %g the published %g kpc slab would be only %.1f "
                 "light-layer particle spacings (%.1f kernel radii) thick and the instability "
                 "would damp out; using a %.3g kpc slab (the problem is 2D; %d particles)",
                 resolution, PUBLISHED_THICKNESS,
                 PUBLISHED_THICKNESS / _light_spacing(ic), PUBLISHED_THICKNESS / _light_h(ic),
                 kwargs["thickness"], len(ic["mass"]))
    ic["params"].update(resolution=float(resolution), thickness=float(kwargs["thickness"]),
                        thickened=bool(thickened))
    return ic


def _light_spacing(ic) -> float:
    return float((ic["mass"][0] / ic["params"]["rho_2"]) ** (1.0 / 3.0))


def _light_h(ic) -> float:
    from pesph.ics.generators import H_OVER_SPACING

    return H_OVER_SPACING * _light_spacing(ic)


def _interface_distance(pos: np.ndarray, params: Mapping, box_normal: float) -> np.ndarray:
    """Signed-free distance of each particle to the nearest interface along the normal axis."""
    xn = np.asarray(pos)[:, params["normal_axis"]]
    d = np.full(len(xn), np.inf)
    for x_int in params["interfaces"]:
        dd = xn - x_int
        dd -= box_normal * np.round(dd / box_normal)
        d = np.minimum(d, np.abs(dd))
    return d


def mode_amplitude(pos: np.ndarray, vel: np.ndarray, mass: np.ndarray, density: np.ndarray,
                   params: Mapping, box_normal: float = 256.0) -> float:
    """Amplitude of the seeded mode of the interface-normal velocity.

    Least-squares projection of v_n (the velocity along ``params["normal_axis"]``) onto the linear
    eigenmode e(d) [cos(k y), sin(k y)], with y along the flow, k = 2 pi / lambda and
    e(d) = exp(-k d), d the distance to the nearest interface; volume weights V_i = m_i / rho_i
    (a variant of McNally, Lyra & Passy 2012, eqs. 10-13, who weight by exp(-4 pi |d|) and h^2):

        S = sum V e v_n sin(k y),  C = sum V e v_n cos(k y),  D = sum V e^2,
        A = 2 sqrt(S^2 + C^2) / D.

    A pure mode v_n = A_0 e(d) sin(k y + phi) gives A = A_0 exactly (on a uniform sampling).

    Parameters
    ----------
    pos, vel : ndarray (N, 3)
    mass, density : ndarray (N,)
    params : mapping
        ``ic["params"]`` (normal_axis, flow_axis, interfaces, wavelength).
    box_normal : float
        Box length along the normal axis (for the periodic distance).

    Returns
    -------
    float
        Mode amplitude in velocity units (km/s).
    """
    k = 2 * np.pi / params["wavelength"]
    y = np.asarray(pos)[:, params["flow_axis"]]
    vn = np.asarray(vel)[:, params["normal_axis"]]
    vol = np.asarray(mass, float) / np.asarray(density, float)
    e = np.exp(-k * _interface_distance(pos, params, box_normal))
    s = np.sum(vol * e * vn * np.sin(k * y))
    c = np.sum(vol * e * vn * np.cos(k * y))
    d = np.sum(vol * e**2)
    return float(2 * np.hypot(s, c) / d)


def mixing_fraction(mass: np.ndarray, density: np.ndarray, u: np.ndarray, params: Mapping,
                    gamma: float = 5.0 / 3.0, margin: float = 0.1) -> float:
    """Mass fraction of gas with intermediate entropy (a mixing measure).

    The entropic function A = (gamma - 1) u / rho^(gamma-1) of each particle is placed on the
    scale x = (ln A - ln A_1) / (ln A_2 - ln A_1) between the two initial phases; gas with
    ``margin`` < x < 1 - ``margin`` counts as mixed. 0 for the initial two-phase state (up to the
    SPH smoothing of the interface), growing as the layers mix.
    """
    a = (gamma - 1) * np.asarray(u, float) / np.asarray(density, float) ** (gamma - 1)
    x = (np.log(a) - np.log(params["A_1"])) / (np.log(params["A_2"]) - np.log(params["A_1"]))
    mixed = (x > margin) & (x < 1 - margin)
    mass = np.asarray(mass, float)
    return float(mass[mixed].sum() / mass.sum())


def linear_amplitude(t, a0: float, params: Mapping):
    """Linear-theory amplitude a0 exp(sigma t), sigma = 2 pi / tau_KH (eq. 23)."""
    return a0 * np.exp(params["growth_rate"] * np.asarray(t, dtype=float))


def fit_growth_rate(times: Sequence[float], amplitudes: Sequence[float],
                    t_min: float | None = None, t_max: float | None = None) -> float:
    """Exponential growth rate from a least-squares fit of ln A(t) over [t_min, t_max].

    Defaults: t_min = first time > 0, t_max = :func:`saturation_time` (linear phase only).
    """
    t = np.asarray(times, float)
    a = np.asarray(amplitudes, float)
    t_min = t[t > 0].min() if t_min is None else t_min
    t_max = saturation_time(t, a) if t_max is None else t_max
    sel = (t >= t_min) & (t <= t_max) & (a > 0)
    if sel.sum() < 2:
        return float("nan")
    return float(np.polyfit(t[sel], np.log(a[sel]), 1)[0])


def saturation_time(times: Sequence[float], amplitudes: Sequence[float],
                    fraction: float = 0.9) -> float:
    """Saturation-time estimator: the first time A(t) reaches ``fraction`` of its maximum.

    The mode grows exponentially, then saturates as the billows roll up and the amplitude stops
    growing (or falls); the first crossing of 90 % of the maximum is robust to noise after
    saturation, unlike the time of the maximum itself. NaN when the mode did not saturate
    within the samples (see :func:`saturation_state`).
    """
    t = np.asarray(times, float)
    a = np.asarray(amplitudes, float)
    if saturation_state(t, a) != "saturated":
        return float("nan")
    return float(t[np.nonzero(a >= fraction * np.nanmax(a))[0][0]])


def saturation_state(times: Sequence[float], amplitudes: Sequence[float],
                     min_growth: float = 2.0) -> str:
    """Whether the mode saturated within the samples.

    ``"no growth"``: the amplitude never exceeded ``min_growth`` times its initial value (a
    damped or stalled mode; a saturation time would be meaningless); ``"still growing"``: the
    maximum is the last sample, so saturation lies beyond the run; else ``"saturated"``.
    """
    a = np.asarray(amplitudes, float)
    if len(a) < 2 or not np.nanmax(a) > min_growth * a[0]:
        return "no growth"
    if int(np.nanargmax(a)) == len(a) - 1:
        return "still growing"
    return "saturated"


def metrics(snap: Mapping, params: Mapping, time: float | None = None,
            gamma: float = 5.0 / 3.0, a0: float | None = None) -> dict:
    """Single-snapshot KH diagnostics: mode amplitude (vs linear theory if ``a0``) and mixing.

    Parameters
    ----------
    snap : mapping
        Snapshot: pos, vel, mass, density, u, [time].
    params : mapping
        ``ic["params"]``.
    time : float, optional
        Default ``snap["time"]``.
    a0 : float, optional
        Mode amplitude at t = 0 (from the initial snapshot); enables the linear-theory column.
        The t = 0 amplitude of the seeded Gaussian-envelope perturbation is about 0.6 dv.
    """
    t = float(snap["time"] if time is None else time)
    amp = mode_amplitude(snap["pos"], snap["vel"], snap["mass"], snap["density"], params)
    out = {"problem": NAME, "time": t, "time_over_tau_KH": t / params["tau_KH"]}
    if a0 is not None:
        lin = float(linear_amplitude(t, a0, params))
        out["mode_amplitude"] = metric(amp, lin, amp / lin - 1.0, None,
                                       "v_n projected on the k = 2 pi/lambda eigenmode vs "
                                       "a0 exp(sigma t) (valid only before saturation)")
    else:
        out["mode_amplitude"] = metric(amp, None, None, None, "v_n projected on the eigenmode")
    out["mixing_fraction"] = metric(mixing_fraction(snap["mass"], snap["density"], snap["u"],
                                                    params, gamma), None, None, None,
                                    "mass fraction with 0.1 < x_entropy < 0.9")
    return out


def interface_support_radius(snap: Mapping, params: Mapping) -> float:
    """Kernel support radius H at the interfaces: the mean of the two layers' median H in
    ``snap`` (code length)."""
    dense = np.asarray(snap["density"]) > np.sqrt(params["rho_1"] * params["rho_2"])
    h = np.asarray(snap["h"])
    return float(0.5 * (np.median(h[dense]) + np.median(h[~dense])))


def resolved_growth_rate(params: Mapping, H: float, kernel: str = "quintic") -> float:
    """Linear-theory growth rate of the set-up's interface as a kernel of support H resolves it
    (:func:`pesph.exact.kelvin_helmholtz.kernel_smoothed_layer`), 1 / code time."""
    from pesph.exact.kelvin_helmholtz import kernel_smoothed_layer

    k = 2.0 * np.pi / params["wavelength"]
    return kernel_smoothed_layer(k, params["v_rel"], params["rho_1"], params["rho_2"], H, kernel)


def series_metrics(times: Sequence[float], amplitudes: Sequence[float], params: Mapping,
                   mixing: Sequence[float] | None = None, H: float | None = None,
                   kernel: str = "quintic") -> dict:
    """Time-series KH diagnostics: fitted growth rate vs linear theory, saturation time.

    Parameters
    ----------
    times, amplitudes : sequences
        Output times and :func:`mode_amplitude` values (include t = 0).
    params : mapping
        ``ic["params"]``.
    mixing : sequence, optional
        :func:`mixing_fraction` values at the same times (reported at the last time).
    H, kernel : optional
        Support radius at the interface (:func:`interface_support_radius`) and kernel name: adds
        ``growth_rate_resolved``, the fitted rate against the linear rate of the interface as
        that kernel resolves it (reported, not judged: SPH adds viscous damping and, for
        DESPH, surface tension on top of the smoothing; docs/validation.md).
    """
    state = saturation_state(times, amplitudes)
    t = np.asarray(times, float)
    # Linear phase: up to saturation, or the whole run while the mode is still growing.
    rate = fit_growth_rate(times, amplitudes, t_max=None if state == "saturated" else t.max())
    sigma = params["growth_rate"]
    t_sat = saturation_time(times, amplitudes)
    growth = metric(rate, sigma, rate / sigma - 1.0, TOLERANCES["growth_rate"],
                    "ln A fit over the linear phase vs 2 pi / tau_KH")
    judge_at(growth, params.get("resolution"), MIN_RESOLUTION["growth_rate"])
    saturation = metric(t_sat, params["tau_KH"], t_sat / params["tau_KH"], None,
                        "first time A >= 0.9 max A; error column = t_sat / tau_KH")
    if state != "saturated":
        saturation.update(value=None, error=None, verdict=(
            f"not reached by t = {t.max() / params['tau_KH']:.2f} tau_KH ({state})"))
    out = {
        "problem": NAME,
        "growth_rate": growth,
        "saturation_time": saturation,
        "amplitude_growth": metric(float(np.max(amplitudes) / amplitudes[0]), None, None, None,
                                   "max A / A(0)"),
    }
    if H is not None:
        sigma_h = resolved_growth_rate(params, H, kernel)
        out["growth_rate_resolved"] = metric(
            rate, sigma_h, rate / sigma_h - 1.0 if sigma_h > 0 else None, None,
            f"ln A fit vs the linear rate of the interface smoothed by the {kernel} kernel, "
            f"H = {H:.3g} (vortex sheet x {sigma_h / sigma:.3f})")
        out["growth_rate_resolved"]["kernel"] = kernel
    if mixing is not None:
        out["mixing_final"] = metric(float(mixing[-1]), None, None, None,
                                     "mixed mass fraction at the last time")
    return out


def density_map(snap: Mapping, box, n_pix: int = 256) -> np.ndarray:
    """Mean density through the slab: SPH-kernel projection along z divided by L_z.

    Returns an (n_pix, n_pix) array indexed [x, y].
    """
    h = snap.get("h")
    h = default_h(snap["mass"], snap["density"]) if h is None else np.asarray(h)
    pos = np.asarray(snap["pos"])
    sigma = deposit_2d(pos[:, 0], pos[:, 1], snap["mass"], h, (0, box[0], 0, box[1]),
                       (n_pix, n_pix), periodic=True)
    return sigma / box[2]


def plot(snap: Mapping, params: Mapping, path, box=(256.0, 256.0, 8.0), n_pix: int = 256,
         time: float | None = None, label: str = ""):
    """Density map (Huang et al. 2019 Fig. 1 style), projected through the thin slab."""
    t = float(snap["time"] if time is None else time)
    rho = density_map(snap, box, n_pix)
    fig, ax = new_figure(figsize=(5, 4.5))
    im = ax.imshow(rho.T, origin="lower", extent=(0, box[0], 0, box[1]), cmap="viridis",
                   vmin=0.8 * params["rho_2"], vmax=1.1 * params["rho_1"])
    fig.colorbar(im, ax=ax, label=r"$\rho$ [$10^{10} M_\odot$ kpc$^{-3}$]")
    ax.set_xlabel("x [kpc]")
    ax.set_ylabel("y [kpc] (flow direction)")
    ax.set_title(f"Kelvin-Helmholtz{f' ({label})' if label else ''}\nt = "
                 f"{t / params['tau_KH']:.2f} " + r"$\tau_{KH}$" + f" ({t / GYR_IN_CODE:.2f} Gyr)",
                 fontsize=10)
    save_figure(fig, path)


def plot_series(times, amplitudes, params: Mapping, path, labels=None, title: str | None = None,
                resolved: Mapping[str, float] | None = None):
    """Mode amplitude vs time (one or several runs) against linear theory: the vortex sheet
    (Chandrasekhar 1961 §101) and, with ``resolved`` ({kernel name: rate}), the linear rate of the
    kernel-smoothed interface (:func:`resolved_growth_rate`) as dotted lines."""
    fig, ax = new_figure(figsize=(6, 4))
    runs = [amplitudes] if np.ndim(amplitudes[0]) == 0 else amplitudes
    time_runs = [times] * len(runs) if np.ndim(times[0]) == 0 else times
    t_max, a_all = 0.0, []
    for i, (t, a) in enumerate(zip(time_runs, runs)):
        t = np.asarray(t) / params["tau_KH"]
        t_max = max(t_max, float(np.max(t)))
        a_all.extend(np.asarray(a, float).tolist())
        ax.semilogy(t, a, "o-", ms=3, label=(labels[i] if labels else None))
    a_all = np.asarray(a_all)
    a_all = a_all[np.isfinite(a_all) & (a_all > 0)]
    lo, hi = (a_all.min(), a_all.max()) if len(a_all) else (1e-3, 1.0)
    # Linear theory over the runs' time span, clipped to a decade around the data: exp(sigma t)
    # reaches ~3e5 A0 at 2 tau_KH and would otherwise squash the measured curves.
    t0 = np.linspace(0, t_max, 200)
    lin = linear_amplitude(t0 * params["tau_KH"], runs[0][0], params)
    keep = lin <= 10 * hi
    ax.semilogy(t0[keep], lin[keep], "k--", label=r"linear theory $A_0 e^{\sigma t}$")
    for name, rate in (resolved or {}).items():
        lin_r = runs[0][0] * np.exp(rate * t0 * params["tau_KH"])
        keep = lin_r <= 10 * hi
        ax.semilogy(t0[keep], lin_r[keep], ":", color="grey",
                    label=rf"smoothed interface ({name}): $\sigma$ = {rate / params['growth_rate']:.2f}"
                          r" $\sigma_{\rm sheet}$")
    ax.set_ylim(0.5 * lo, 10 * hi)
    ax.set_xlim(0, t_max * 1.02 if t_max > 0 else 1)
    ax.set_xlabel(r"$t / \tau_{KH}$")
    ax.set_ylabel("mode amplitude [km/s]")
    ax.set_title(title or "Kelvin-Helmholtz: amplitude of the seeded mode", fontsize=10)
    ax.grid(alpha=0.3, which="major")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_figure(fig, path)
