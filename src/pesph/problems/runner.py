"""Run a standard problem end to end: ICs -> :class:`pesph.driver.Simulation` -> metrics, figures.

Python API (the ``pesph problem``, ``pesph compare`` and ``pesph convergence`` commands call it)::

    from pesph.problems.runner import run_problem, compare, convergence
    m = run_problem("sedov", scheme="desph", resolution=0.125, output="sedov_desph")
    table = compare("kelvin_helmholtz", ["desph", "pesph", "pesph-cd10-ac"], resolution=0.05,
                    output="kh_compare")
    conv = convergence("gresho", [0.0156, 0.125], output="gresho_conv")

Output directory of one run::

    ics.hdf5                 the generated initial conditions (pesph.io.write_ic)
    used_parameters.yml, <basename>_NNNN.hdf5, statistics.csv, timings*, restart/  (the driver)
    metrics.json             diagnostics with reference values, errors and time series
    *.png                    figures from the snapshots

Scheme selection: ``scheme`` names a preset (Huang et al. 2019 Table 1). The preset then takes
precedence over the numerics the problem's ``params.yml`` sets (its keys that the preset also sets
are dropped), after which the problem's :data:`SCHEME_OVERRIDES` are applied: choices Huang et al.
2019 make for that problem whatever the scheme (e.g. the Sedov runs of their Appendix A all use
the time-step limiter; the PESPH row of their Fig. 1 uses constant viscosity). ``scheme=None``
runs ``params.yml`` as it is; ``params`` gives another parameter file.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import time as _time
from pathlib import Path
from typing import Any, Mapping, Sequence

import h5py
import numpy as np

from pesph.config import config_from_dict, read_yaml
from pesph.config.presets import PRESETS
from pesph.io.ic import header_scalar
from pesph.problems import get_problem
from pesph.problems.common import (dump_json, format_verdict, new_figure, save_figure,
                                   to_jsonable)

log = logging.getLogger("pesph")

#: Per problem and scheme: parameters applied after the preset (see module docstring).
#: ``"*"`` applies to every scheme.
SCHEME_OVERRIDES: dict[str, dict[str, dict[str, dict[str, Any]]]] = {
    # Huang et al. 2019 App. A: "all the simulations above use the time-step limiter",
    # Courant factor 0.05.
    "sedov": {"*": {"TimeIntegration": {"limiter": True, "courant": 0.05}}},
    # Huang et al. 2019 Fig. 1: top and middle rows use "a constant parameter for the
    # artificial viscosity".
    "kelvin_helmholtz": {"pesph": {"Viscosity": {"scheme": "constant", "alpha": 1.0,
                                                 "balsara": True}}},
}

#: Schemes of Huang et al. 2019's comparison figures.
DEFAULT_SCHEMES = ("desph", "pesph", "pesph-cd10-ac")

#: Snapshot datasets the diagnostics need (name in the snapshot dict -> HDF5 dataset).
_FIELDS = {"pos": "Coordinates", "vel": "Velocities", "mass": "Masses", "density": "Density",
           "u": "InternalEnergy", "pressure": "Pressure", "h": "SmoothingLength",
           "entropy": "Entropy", "ids": "ParticleIDs"}


def canonical(name: str) -> str:
    """The problem's package name (``kh`` -> ``kelvin_helmholtz``)."""
    return get_problem(name).NAME


# ------------------------------------------------------------------------------ configuration
def build_parameters(name: str, ic: Mapping, ic_file: str | os.PathLike,
                     scheme: str | None = None, params_file: str | os.PathLike | None = None,
                     time_end: float | None = None) -> dict:
    """The parameter mapping of one run (see the module docstring for the precedence).

    Parameters
    ----------
    name : str
        Problem name.
    ic : mapping
        IC dict of :func:`pesph.ics.make_ics` (its ``box_size`` goes into InitialConditions).
    ic_file : path
        The IC file the run reads.
    scheme : str, optional
        Preset name (``desph``, ``pesph``, ``pesph-cd10-ac``).
    params_file : path, optional
        Parameter file instead of the problem's ``params.yml``.
    time_end : float, optional
        Shorter run (code units); snapshot times beyond it are dropped.
    """
    prob = get_problem(name)
    data = copy.deepcopy(read_yaml(params_file or prob.PARAMS_FILE))
    if scheme is not None:
        if scheme not in PRESETS:
            from pesph.errors import ConfigError

            raise ConfigError(f"unknown scheme {scheme!r}; presets: {', '.join(PRESETS)}")
        for section, keys in PRESETS[scheme].items():
            body = data.get(section) or {}
            for key in keys:
                body.pop(key, None)
            if body:
                data[section] = body
            else:
                data.pop(section, None)
        data.setdefault("Hydro", {})["preset"] = scheme
        overrides = SCHEME_OVERRIDES.get(prob.NAME, {})
        for layer in (overrides.get("*", {}), overrides.get(scheme, {})):
            for section, body in layer.items():
                data.setdefault(section, {}).update(body)
    ti = data.setdefault("TimeIntegration", {})
    if time_end is not None:
        ti["time_end"] = float(time_end)
        snaps = data.setdefault("Snapshots", {})
        if snaps.get("times") is not None:
            kept = [t for t in snaps["times"] if t < time_end * (1 - 1e-6)]
            snaps["times"] = kept + [float(time_end)]
    init = data.setdefault("InitialConditions", {})
    init["file"] = os.fspath(Path(ic_file).resolve())
    init["periodic"] = bool(ic.get("periodic", True))
    init["box_size"] = [float(b) for b in ic["box_size"]]
    return data


# ------------------------------------------------------------------------------ snapshots
def read_snapshot(path: str | os.PathLike) -> dict:
    """The datasets the diagnostics use (:mod:`pesph.problems.common` snapshot) and the time."""
    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        gas = f["PartType0"]
        for key, ds in _FIELDS.items():
            if ds in gas:
                out[key] = gas[ds][()]
        out["time"] = header_scalar(f["Header"].attrs, "Time")
    return out


def _snapshot_paths(output: Path, config) -> list[Path]:
    snaps = config.Snapshots
    return sorted((output / snaps.subdir).glob(f"{snaps.basename}_*.hdf5"))


# ------------------------------------------------------------------------------ diagnostics
def analyse(name: str, snaps: Sequence[Mapping], params: Mapping, box, gamma: float = 5 / 3,
            formulation: str | None = None, kernel: str | None = None) -> dict:
    """Per-snapshot metrics and the problem's time series.

    Returns
    -------
    dict
        ``snapshots`` (the problem's ``metrics`` at each output), ``final`` (those of the last
        output), ``series`` (time series and their metrics: Sedov shock radius at each output,
        KH mode amplitude, growth rate and saturation time, blob cloud fraction).
    """
    prob = get_problem(name)
    key = prob.NAME
    per: list[dict] = []
    series: dict[str, Any] = {}
    if key == "sedov":
        for s in snaps:
            if s["time"] > 0:
                per.append(prob.metrics(s, params, gamma=gamma, box=box))
        series = {"time": [m["time"] for m in per],
                  "time_Myr": [m["time"] / _myr() for m in per],
                  "shock_radius": [m["shock_radius"]["value"] for m in per],
                  "R_s_analytic": [m["R_s_analytic"] for m in per],
                  "shock_radius_error": [m["shock_radius"]["error"] for m in per],
                  "shock_front_radius": [m["shock_front_radius"]["value"] for m in per],
                  "shock_front_radius_error": [m["shock_front_radius"]["error"] for m in per],
                  "energy_error": [m["energy"]["error"] for m in per]}
    elif key == "kelvin_helmholtz":
        a0 = prob.mode_amplitude(snaps[0]["pos"], snaps[0]["vel"], snaps[0]["mass"],
                                 snaps[0]["density"], params, box_normal=float(box[0]))
        for s in snaps:
            per.append(prob.metrics(s, params, gamma=gamma, a0=a0))
        times = [m["time"] for m in per]
        amps = [m["mode_amplitude"]["value"] for m in per]
        mix = [m["mixing_fraction"]["value"] for m in per]
        H = prob.interface_support_radius(snaps[0], params) if "h" in snaps[0] else None
        series = prob.series_metrics(times, amps, params, mixing=mix, H=H,
                                     kernel=kernel or "quintic")
        series.update({"time": times, "time_over_tau_KH": [t / params["tau_KH"] for t in times],
                       "mode_amplitude": amps, "mixing_fraction": mix})
    elif key == "blob":
        initial = snaps[0] if snaps and snaps[0]["time"] == 0 else None
        for s in snaps:
            same_order = (initial is not None and "ids" in s and "ids" in initial
                          and np.array_equal(s["ids"], initial["ids"]))
            per.append(prob.metrics(s, params, initial=initial if same_order else None,
                                    gamma=gamma))
        times = [m["time"] for m in per]
        fracs = [m["cloud_mass_fraction"]["value"] for m in per]
        series = prob.series_metrics(times, fracs, params, formulation=formulation)
        series.update({"time": times, "time_Gyr": [m["time_Gyr"] for m in per],
                       "cloud_mass_fraction": fracs})
    elif key == "sod":
        for s in snaps:
            if s["time"] > 0:
                per.append(prob.metrics(s, params, gamma=gamma))
    elif key == "gresho":
        for s in snaps:
            per.append(prob.metrics(s, params))
        series = {"time": [m["time"] for m in per],
                  "l1_vphi": [m["l1_vphi"]["value"] for m in per]}
    return {"snapshots": per, "final": per[-1] if per else None, "series": series}


def _myr() -> float:
    from pesph.ics.units import MYR_IN_CODE

    return MYR_IN_CODE


def _nearest(snaps: Sequence[Mapping], t: float) -> Mapping:
    return min(snaps, key=lambda s: abs(s["time"] - t))


def make_figures(name: str, snaps: Sequence[Mapping], params: Mapping, box, output: Path,
                 result: Mapping, label: str = "") -> list[str]:
    """The problem's figures of one run (PNG in ``output``); returns the file names."""
    prob = get_problem(name)
    key = prob.NAME
    out: list[str] = []

    def save(fname, func, *args, **kw):
        func(*args, output / fname, **kw)
        out.append(fname)

    last = snaps[-1]
    if key == "sedov":
        save("sedov_density.png", prob.plot, last, params, box=box, label=label)
        ser = result["series"]
        if ser.get("time"):
            fig, ax = new_figure(figsize=(5, 3.5))
            tt = np.linspace(0, max(ser["time"]) * 1.05, 200)
            ax.plot(np.asarray(ser["time_Myr"]), ser["shock_radius"], "o", label=label or "SPH")
            r_ref = [prob.reference(np.array([0.0]), t, params)["R_s"] for t in tt[1:]]
            ax.plot(tt[1:] / _myr(), r_ref, "k-", label="Sedov-Taylor")
            ax.set_xlabel("t [Myr]")
            ax.set_ylabel("shock radius (densest radial bin) [kpc]")
            ax.set_title(f"Sedov-Taylor blast{f' ({label})' if label else ''}: shock radius "
                         f"to t = {max(ser['time_Myr']):.0f} Myr", fontsize=10)
            ax.legend()
            save_figure(fig, output / "sedov_shock_radius.png")
            out.append("sedov_shock_radius.png")
    elif key == "kelvin_helmholtz":
        for k in (1, 2):
            t = k * params["tau_KH"]
            if last["time"] >= 0.75 * t:
                save(f"kh_density_{k}tau.png", prob.plot, _nearest(snaps, t), params, box=box,
                     label=label)
        if last["time"] < 0.75 * params["tau_KH"]:
            save("kh_density_final.png", prob.plot, last, params, box=box, label=label)
        ser = result["series"]
        save("kh_mode_amplitude.png", prob.plot_series, ser["time"], ser["mode_amplitude"],
             params, labels=[label or "SPH"],
             title=f"Kelvin-Helmholtz{f' ({label})' if label else ''}: seeded-mode amplitude")
    elif key == "blob":
        save("blob_density.png", prob.plot, _nearest(snaps, params["tau_KH"]), params, box=box,
             label=label)
        ser = result["series"]
        save("blob_cloud_fraction.png", prob.plot_series,
             {label or "SPH": (ser["time"], ser["cloud_mass_fraction"])},
             title=f"Blob{f' ({label})' if label else ''}: cloud mass to "
                   f"t = {last['time'] / _myr() / 1e3:.2f} Gyr")
    elif key == "sod":
        save("sod_profiles.png", prob.plot, last, params, label=label)
    elif key == "gresho":
        save("gresho_vphi.png", prob.plot, last, params, label=label)
    return out


# ------------------------------------------------------------------------------ one run
def run_problem(name: str, scheme: str | None = None, resolution: float = 1.0,
                output: str | os.PathLike = "problem_output", params: str | os.PathLike | None
                = None, threads: int | None = None, overwrite: bool = False, seed: int = 0,
                time_end: float | None = None, figures: bool = True,
                ic_kwargs: Mapping | None = None, ic: Mapping | None = None) -> dict:
    """Generate the ICs, run them through :class:`pesph.driver.Simulation`, analyse.

    Parameters
    ----------
    name : str
        ``sedov``, ``kelvin_helmholtz`` (``kh``), ``blob``, ``sod`` or ``gresho``.
    scheme : str, optional
        Preset; None: the problem's ``params.yml`` as it is.
    resolution : float
        Particle-number factor of :func:`pesph.ics.make_ics` (1 = the published set-up).
    output : path
        Output directory.
    params : path, optional
        Parameter file instead of the problem's ``params.yml``.
    threads : int, optional
        OpenMP threads.
    overwrite : bool
        Replace an earlier run's outputs in ``output``.
    seed : int
        IC seed (glasses).
    time_end : float, optional
        Stop earlier than the problem's end time (code units; smoke tests).
    figures : bool
        Write the PNG figures.
    ic_kwargs : mapping, optional
        Extra keywords of the IC generator (e.g. ``lattice="glass"``).
    ic : mapping, optional
        Ready-made ICs (``compare`` passes the same ones to every scheme).

    Returns
    -------
    dict
        The content of ``metrics.json``: ``problem``, ``scheme``, ``resolution``,
        ``n_particles``, ``wall_seconds``, ``steps``, ``snapshots``/``final``/``series``
        (see :func:`analyse`), ``figures``.
    """
    from pesph.driver import Simulation
    from pesph.io import write_ic

    prob = get_problem(name)
    out = Path(output)
    if ic is None:
        ic = prob.make_ics(resolution=resolution, seed=seed, **dict(ic_kwargs or {}))
    ic_path = out / "ics.hdf5"
    data = build_parameters(prob.NAME, ic, ic_path, scheme, params, time_end)
    config = config_from_dict(data, source=f"{prob.NAME}/params.yml")
    sim = Simulation(config, out, threads=threads, overwrite=overwrite)
    write_ic(ic_path, ic["pos"], ic["vel"], ic["mass"], ic["u"], box_size=ic["box_size"],
             h=ic["h"], ids=ic["ids"], overwrite=True)
    t0 = _time.perf_counter()
    result = sim.run()
    wall = _time.perf_counter() - t0
    snaps = [read_snapshot(p) for p in _snapshot_paths(out, config)]
    box = np.asarray(ic["box_size"], float)
    gamma = float(config.Hydro.gamma)
    analysis = analyse(prob.NAME, snaps, ic["params"], box, gamma, config.Hydro.formulation,
                       config.Kernel.name)
    metrics = {
        "problem": prob.NAME, "scheme": scheme or config.Hydro.preset,
        "scheme_detail": _scheme_detail(config), "resolution": float(resolution),
        "seed": int(seed), "n_particles": int(len(ic["mass"])), "status": result["status"],
        "steps": int(result["steps"]), "wall_seconds": wall,
        "threads": sim.threads, "time_end": float(config.TimeIntegration.time_end),
        "ic_params": ic["params"], **analysis,
    }
    metrics["notes"] = _known_issues(prob.NAME, analysis, config)
    if figures and snaps:
        metrics["figures"] = make_figures(prob.NAME, snaps, ic["params"], box, out, analysis,
                                          label=metrics["scheme"] or "")
    dump_json(metrics, out / "metrics.json")
    return to_jsonable(metrics)


def _known_issues(name: str, analysis: Mapping, config) -> list[str]:
    """Pointers to the documented explanation of a result the docs already know about."""
    notes = []
    series = analysis.get("series") or {}
    growth = series.get("growth_rate") if name == "kelvin_helmholtz" else None
    if growth and growth.get("passed") is None and "growth_rate_resolved" in series:
        notes.append("below resolution 1 the growth rate is compared with the linear rate of the "
                     "kernel-smoothed interface (growth_rate_resolved; docs/validation.md, "
                     "Kelvin-Helmholtz)")
    return notes


def _scheme_detail(config) -> str:
    v = config.Viscosity
    return (f"{config.Hydro.formulation}, {config.Kernel.name}-{config.Kernel.n_ngb:g}, "
            f"viscosity {v.scheme}"
            + (f" (alpha_max {v.alpha_max:g})" if v.scheme != "constant" else
               f" (alpha {v.alpha:g})")
            + f", conduction {'on' if config.Conduction.enabled else 'off'}, "
              f"limiter {'on' if config.TimeIntegration.limiter else 'off'}")


# ------------------------------------------------------------------------------ comparisons
#: Headline metrics of the comparison table: (key path, label). Paths index ``final`` or
#: ``series`` of :func:`analyse`.
TABLE_METRICS = {
    "sedov": [("final.shock_radius", "R_peak / R_s - 1"),
              ("final.shock_front_radius", "R_front / R_s - 1"),
              ("final.l1_density", "L1(rho)/rho_2"),
              ("final.peak_density", "peak rho / rho_2"), ("final.energy", "dE / E")],
    "kelvin_helmholtz": [("series.growth_rate", "growth rate / sigma - 1"),
                         ("series.saturation_time", "t_sat / tau_KH"),
                         ("series.amplitude_growth", "max A / A0"),
                         ("series.mixing_final", "mixed fraction (end)")],
    "blob": [("series.final_fraction", "cloud fraction (end)"),
             ("series.half_mass_time", "t(f < 0.5) / tau_KH")],
    "sod": [("final.l1_rho", "L1(rho)"), ("final.l1_P", "L1(P)"), ("final.l1_v", "L1(v)"),
            ("final.pressure_blip", "contact blip")],
    "gresho": [("final.l1_vphi", "L1(v_phi)")],
}


def _lookup(metrics: Mapping, path: str):
    obj: Any = metrics
    for part in path.split("."):
        if not isinstance(obj, Mapping) or part not in obj:
            return None
        obj = obj[part]
    return obj


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        return "nan" if not math.isfinite(x) else f"{x:.4g}"
    return str(x)


def metrics_table(name: str, runs: Mapping[str, Mapping]) -> str:
    """Markdown table: one row per scheme, the headline value and error of each metric."""
    key = canonical(name)
    cols = TABLE_METRICS[key]
    head = ["scheme", "N", "wall [s]"] + [lab for _, lab in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scheme, m in runs.items():
        row = [scheme, str(m["n_particles"]), f"{m['wall_seconds']:.0f}"]
        for path, _label in cols:
            e = _lookup(m, path)
            if not isinstance(e, Mapping):
                row.append("-")
                continue
            # Errors are relative errors (or ratios) where a reference exists, else the value.
            show = e["error"] if e.get("error") is not None and path.split(".")[-1] in (
                "shock_radius", "shock_front_radius", "energy", "growth_rate", "saturation_time",
                "half_mass_time") else e["value"]
            if e.get("value") is None and e.get("verdict"):
                row.append(str(e["verdict"]))
                continue
            mark = "" if e.get("passed") is None else (" (ok)" if e["passed"] else " (fail)")
            if str(e.get("verdict", "")).startswith("not judged"):
                mark = " (not judged)"
            row.append(_fmt(show) + mark)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def compare(name: str, schemes: Sequence[str] = DEFAULT_SCHEMES, resolution: float = 1.0,
            output: str | os.PathLike = "compare_output", threads: int | None = None,
            overwrite: bool = False, seed: int = 0, time_end: float | None = None,
            ic_kwargs: Mapping | None = None) -> dict:
    """Run one problem with several schemes on identical ICs; side-by-side figure and table.

    Each scheme runs in ``output/<scheme>/`` (a full :func:`run_problem` output); ``output``
    receives ``compare_<problem>.png`` (Huang et al. 2019 Fig. 1 / Figs. 2-3 / Fig. A1 layout),
    for KH and the blob also the time-series figure, and ``compare_metrics.md`` /
    ``compare_metrics.json``.

    Returns
    -------
    dict
        scheme -> metrics of :func:`run_problem`, plus ``"table"`` (the markdown text).
    """
    prob = get_problem(name)
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    ic = prob.make_ics(resolution=resolution, seed=seed, **dict(ic_kwargs or {}))
    runs: dict[str, dict] = {}
    snaps: dict[str, list] = {}
    for scheme in schemes:
        sub = out / scheme
        runs[scheme] = run_problem(prob.NAME, scheme=scheme, resolution=resolution, output=sub,
                                   threads=threads, overwrite=overwrite, seed=seed,
                                   time_end=time_end, ic=ic, figures=False)
        cfg = config_from_dict(read_yaml(sub / "used_parameters.yml"))
        snaps[scheme] = [read_snapshot(p) for p in _snapshot_paths(sub, cfg)]
    box = np.asarray(ic["box_size"], float)
    figs = compare_figures(prob.NAME, snaps, ic["params"], box, out, runs)
    table = metrics_table(prob.NAME, runs)
    (out / "compare_metrics.md").write_text(
        f"# {prob.NAME}: scheme comparison (resolution {resolution_text(resolution)}, "
        f"{runs[schemes[0]]['n_particles']} particles)\n\n" + table)
    summary = {s: {"scheme_detail": m["scheme_detail"], "n_particles": m["n_particles"],
                   "wall_seconds": m["wall_seconds"], "final": m["final"],
                   "series": m["series"]} for s, m in runs.items()}
    dump_json({"problem": prob.NAME, "resolution": resolution, "runs": summary,
               "figures": figs}, out / "compare_metrics.json")
    return {**runs, "table": table, "figures": figs}


def resolution_text(res: float) -> str:
    """0.015625 -> '1/64' (how the CLI accepts it), else the number."""
    inv = 1.0 / res if res > 0 else 0.0
    if 0 < res < 1 and abs(inv - round(inv)) < 1e-9 * inv:
        return f"1/{int(round(inv))}"
    return f"{res:g}"


_SOD_LABELS = {"rho": r"$\rho$", "v": r"$v_x$", "P": "P"}


def kh_resolved_rates(runs: Mapping[str, Mapping]) -> dict[str, float]:
    """{kernel: linear growth rate of the kernel-smoothed interface} of KH runs whose metrics
    carry ``growth_rate_resolved`` (one line per kernel in the amplitude figure)."""
    out = {}
    for r in runs.values():
        m = r.get("series", {}).get("growth_rate_resolved") or {}
        if m.get("reference") is not None and np.isfinite(m["reference"]):
            out.setdefault(m.get("kernel", "kernel"), float(m["reference"]))
    return out


def compare_figures(name: str, snaps: Mapping[str, Sequence[Mapping]], params: Mapping, box,
                    output: Path, runs: Mapping[str, Mapping]) -> list[str]:
    """Side-by-side figures of :func:`compare` (layouts of Huang et al. 2019's Fig. 1, Figs. 2-3
    and Fig. A1); returns the file names. Each has a title with the problem, resolution and
    time, a header per column (scheme or time) and a legend."""
    from pesph.ics.units import GYR_IN_CODE

    prob = get_problem(name)
    key = prob.NAME
    schemes = list(snaps)
    n = len(schemes)
    made = []
    first = runs[schemes[0]]
    where = f"resolution {resolution_text(first['resolution'])}, {first['n_particles']} particles"
    if key == "kelvin_helmholtz":
        fig, axes = new_figure(n, 2, figsize=(7.5, 3.4 * n + 0.6), squeeze=False)
        im = None
        t_last = min(snaps[s][-1]["time"] for s in schemes)
        targets = [k * params["tau_KH"] for k in (1, 2)]
        if t_last < 0.75 * targets[1]:  # a shorter run: half-way and the end, not twice the end
            targets = [0.5 * t_last, t_last]
        for i, s in enumerate(schemes):
            for j, t_target in enumerate(targets):
                snap = _nearest(snaps[s], t_target)
                rho = prob.density_map(snap, box, 200)
                ax = axes[i, j]
                im = ax.imshow(rho.T, origin="lower", extent=(0, box[0], 0, box[1]),
                               cmap="viridis", vmin=0.8 * params["rho_2"],
                               vmax=1.1 * params["rho_1"])
                ax.set_title(f"{s}: t = {snap['time'] / params['tau_KH']:.2f} "
                             r"$\tau_{KH}$" + f" ({snap['time'] / GYR_IN_CODE:.2f} Gyr)",
                             fontsize=9)
                ax.set_xlabel("x [kpc]" if i == n - 1 else "")
                ax.set_ylabel("y [kpc] (flow)" if j == 0 else "")
                ax.tick_params(labelsize=7)
                if i < n - 1:
                    ax.set_xticklabels([])
                if j > 0:
                    ax.set_yticklabels([])
        fig.suptitle(f"Kelvin-Helmholtz, {where}: density (rows: schemes)", fontsize=10)
        fig.colorbar(im, ax=axes, shrink=0.6,
                     label=r"$\rho$ [$10^{10}\,M_\odot\,$kpc$^{-3}$]")
        save_figure(fig, output / "compare_kelvin_helmholtz.png")
        made.append("compare_kelvin_helmholtz.png")
        prob.plot_series([runs[s]["series"]["time"] for s in schemes],
                         [runs[s]["series"]["mode_amplitude"] for s in schemes], params,
                         output / "compare_kh_mode_amplitude.png", labels=schemes,
                         title=f"Kelvin-Helmholtz, {where}: seeded-mode amplitude",
                         resolved=kh_resolved_rates(runs))
        made.append("compare_kh_mode_amplitude.png")
    elif key == "blob":
        from pesph.problems.common import deposit_2d, default_h

        fig, axes = new_figure(1, n, figsize=(2.8 * n + 1.2, 7.2), squeeze=False)
        im = None
        for j, s in enumerate(schemes):
            snap = _nearest(snaps[s], params["tau_KH"])
            h = snap.get("h")
            h = default_h(snap["mass"], snap["density"]) if h is None else h
            sig = deposit_2d(snap["pos"][:, 0], snap["pos"][:, 2], snap["mass"], h,
                             (0, box[0], 0, box[2]), (100, 300), periodic=True) / box[1]
            ax = axes[0, j]
            im = ax.imshow(np.log10(np.maximum(sig, 1e-30)).T, origin="lower",
                           extent=(0, box[0], 0, box[2]), cmap="magma",
                           vmin=np.log10(params["rho_amb"]) - 0.2,
                           vmax=np.log10(params["rho_amb"]) + 0.8)
            ax.set_title(f"{s}\nt = {snap['time'] / GYR_IN_CODE:.2f} Gyr", fontsize=9)
            ax.set_xlabel("x [kpc]")
            ax.set_ylabel("z [kpc] (wind)" if j == 0 else "")
            ax.tick_params(labelsize=7)
            if j > 0:
                ax.set_yticklabels([])
        fig.suptitle(f"Blob, {where}: density at the output nearest " r"$\tau_{KH}$"
                     f" = {params['tau_KH'] / GYR_IN_CODE:.2f} Gyr", fontsize=10)
        fig.colorbar(im, ax=axes, shrink=0.6, label=prob.DENSITY_LABEL)
        save_figure(fig, output / "compare_blob.png")
        made.append("compare_blob.png")
        prob.plot_series({s: (runs[s]["series"]["time"],
                              runs[s]["series"]["cloud_mass_fraction"]) for s in schemes},
                         output / "compare_blob_cloud_fraction.png",
                         title=f"Blob, {where}: cloud mass")
        made.append("compare_blob_cloud_fraction.png")
    elif key == "sedov":
        fig, axes = new_figure(1, n, figsize=(4 * n, 3.6), squeeze=False, sharey=True)
        for j, s in enumerate(schemes):
            snap = snaps[s][-1]
            t = snap["time"]
            r = prob.radii(snap, params, box)
            step = max(1, len(r) // 20000)
            ax = axes[0, j]
            ax.plot(r[::step], snap["density"][::step] / params["rho0"], ".",
                    ms=1 if len(r[::step]) > 20000 else 2.5, color="tab:red", label="particles")
            r_s = prob.reference(np.array([0.0]), t, params)["R_s"]
            re = np.linspace(0, 1.5 * r_s, 1500)
            ax.plot(re, prob.reference(re, t, params)["rho"] / params["rho0"], "-",
                    color="tab:blue", label="Sedov-Taylor")
            ax.set_xlim(0, 1.5 * r_s)
            ax.set_title(f"{s}, t = {t / _myr():.1f} Myr", fontsize=9)
            ax.set_xlabel("r [kpc]")
        axes[0, 0].set_ylabel(r"$\rho/\rho_0$")
        axes[0, 0].legend(loc="upper left", fontsize=8, markerscale=6)
        fig.suptitle(f"Sedov-Taylor blast, {where}: radial density", fontsize=10)
        save_figure(fig, output / "compare_sedov.png")
        made.append("compare_sedov.png")
    elif key == "sod":
        from pesph.problems.common import snapshot_pressure

        fig, axes = new_figure(n, 3, figsize=(11, 2.7 * n + 0.6), squeeze=False, sharex=True)
        xe = np.linspace(0, 2, 4001)
        t = snaps[schemes[0]][-1]["time"]
        for i, s in enumerate(schemes):
            snap = snaps[s][-1]
            ex = prob.exact_profile(xe, snap["time"], params)
            x = np.mod(snap["pos"][:, 0], 2.0)
            sim = {"rho": snap["density"], "v": snap["vel"][:, 0],
                   "P": snapshot_pressure(snap, 5 / 3)}
            for j, q in enumerate(("rho", "v", "P")):
                ax = axes[i, j]
                ax.plot(x, sim[q], ".", ms=0.5, color="tab:red", label=f"{s} particles")
                ax.plot(xe, ex[q], "k-", lw=0.8, label="exact")
                ax.set_ylabel((f"{s}\n" if j == 0 else "") + _SOD_LABELS[q], fontsize=9)
                if i == 0:
                    ax.set_title({"rho": "density", "v": "velocity", "P": "pressure"}[q],
                                 fontsize=9)
                if j == 0:
                    ax.legend(fontsize=7, markerscale=10, loc="upper right")
        for ax in axes[-1]:
            ax.set_xlabel("x (code units)")
        fig.suptitle(f"Sod shock tube, {where}, t = {t:.3g} (code units)", fontsize=10)
        fig.subplots_adjust(wspace=0.3)
        save_figure(fig, output / "compare_sod.png")
        made.append("compare_sod.png")
    elif key == "gresho":
        from pesph.exact.gresho import gresho_vphi

        fig, axes = new_figure(1, n, figsize=(4 * n, 3.6), squeeze=False, sharey=True)
        re = np.linspace(0, 0.7, 701)
        for j, s in enumerate(schemes):
            snap = snaps[s][-1]
            r, vphi = prob.cylindrical(snap, params)
            ax = axes[0, j]
            ax.plot(r, vphi, ".", ms=0.5, color="tab:red", label="particles")
            ax.plot(re, gresho_vphi(re), "k-", label="exact")
            ax.set_xlim(0, 0.7)
            ax.set_title(f"{s}, t = {snap['time']:.2f}", fontsize=9)
            ax.set_xlabel("r (code units)")
        axes[0, 0].set_ylabel(r"$v_\phi$ (code units)")
        axes[0, 0].legend(fontsize=8, markerscale=10)
        fig.suptitle(f"Gresho-Chan vortex, {where}", fontsize=10)
        save_figure(fig, output / "compare_gresho.png")
        made.append("compare_gresho.png")
    return made


# ------------------------------------------------------------------------------ convergence
def convergence(name: str = "gresho", resolutions: Sequence[float] = (1 / 64, 1 / 8, 1.0),
                scheme: str | None = None, output: str | os.PathLike = "convergence_output",
                threads: int | None = None, overwrite: bool = False, seed: int = 0,
                time_end: float | None = None, ic_kwargs: Mapping | None = None) -> dict:
    """Gresho L1(v_phi) against resolution and its slope (``pesph.problems.gresho.convergence``).

    Each resolution runs in ``output/res_<resolution>/``; ``output`` receives
    ``convergence.json`` and ``convergence.png`` (L1 vs n_side, log-log, with the fitted slope).
    """
    prob = get_problem(name)
    if prob.NAME != "gresho":
        raise ValueError("convergence is defined for gresho only")
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    n_sides, l1s, runs = [], [], {}
    for res in resolutions:
        m = run_problem("gresho", scheme=scheme, resolution=res, output=out / f"res_{res:g}",
                        threads=threads, overwrite=overwrite, seed=seed, time_end=time_end,
                        ic_kwargs=ic_kwargs, figures=False)
        runs[f"{res:g}"] = {"n_side": m["ic_params"]["n_side"], "n_particles": m["n_particles"],
                            "wall_seconds": m["wall_seconds"],
                            "l1_vphi": m["final"]["l1_vphi"]["value"]}
        n_sides.append(m["ic_params"]["n_side"])
        l1s.append(m["final"]["l1_vphi"]["value"])
    result = prob.convergence(n_sides, l1s) if len(n_sides) >= 2 else {"n_side": n_sides,
                                                                        "l1": l1s}
    result["runs"] = runs
    result["scheme"] = scheme
    from matplotlib.ticker import NullFormatter

    fig, ax = new_figure(figsize=(5, 3.5))
    ax.loglog(n_sides, l1s, "o-", label=scheme or "params.yml")
    if len(n_sides) >= 2:
        p = result["slope"]["value"]
        ns = np.asarray(n_sides, float)
        ax.loglog(ns, l1s[0] * (ns / ns[0]) ** (-p), "k--", label=f"slope {p:.2f}")
    ax.set_xticks(n_sides, [str(int(n)) for n in n_sides])
    ax.xaxis.set_minor_formatter(NullFormatter())
    lo, hi = min(l1s), max(l1s)
    if hi < 3 * lo:  # within a factor 3: label a few values, not every minor tick
        from matplotlib.ticker import FixedLocator, FuncFormatter

        ax.yaxis.set_major_locator(FixedLocator(np.geomspace(lo, hi, 4)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(r"$n_{side}$ (particles across the box)")
    ax.set_ylabel(r"L1($v_\phi$) at t = " + f"{time_end if time_end is not None else 1:g}")
    ax.set_title(f"Gresho-Chan vortex: convergence ({scheme or 'params.yml'})", fontsize=10)
    ax.legend()
    save_figure(fig, out / "convergence.png")
    dump_json(result, out / "convergence.json")
    return to_jsonable(result)


def format_metrics(metrics: Mapping) -> str:
    """Short human-readable summary of a :func:`run_problem` result."""
    lines = [f"{metrics['problem']} ({metrics['scheme_detail']}): {metrics['n_particles']} "
             f"particles, {metrics['steps']} steps, {metrics['wall_seconds']:.1f} s"]
    notes = metrics.get("notes") or []
    for part in ("final", "series"):
        block = metrics.get(part) or {}
        for k, v in block.items():
            if isinstance(v, Mapping) and "value" in v:
                verdict = format_verdict(v)
                if v.get("value") is None and v.get("verdict"):
                    lines.append(f"  {k}: {v['verdict']}")
                    continue
                bound = ""
                if v.get("tolerance") is not None and v.get("passed") is not None:
                    bound = f", bound {_fmt(v['tolerance'])}"
                lines.append(f"  {k}: {_fmt(v['value'])} (reference {_fmt(v['reference'])}, "
                             f"error {_fmt(v['error'])}{bound})" + (f"  {verdict}" if verdict
                                                                    else ""))
    if any(isinstance(v, Mapping) and str(v.get("verdict", "")).startswith("not judged")
           for part in ("final", "series") for v in (metrics.get(part) or {}).values()):
        lines.append("  (metrics marked 'not judged' have tolerances defined for the published "
                     "set-up: resolution 1, full run time; docs/problems.md)")
    lines.extend(f"  note: {n}" for n in notes)
    return "\n".join(lines)


__all__ = ["DEFAULT_SCHEMES", "SCHEME_OVERRIDES", "analyse", "build_parameters", "compare",
           "convergence", "format_metrics", "make_figures", "metrics_table", "read_snapshot",
           "run_problem"]
