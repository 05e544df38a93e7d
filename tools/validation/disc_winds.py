"""The isolated disc galaxy of docs/star-formation.md §6 driving galactic winds (docs/winds.md).

The run is ``examples/isolated_disc/params.yml`` (a 10^10 Msun exponential gas disc in a fixed
10^12 Msun Hernquist halo, PESPH-CD10-AC, cooling, Springel & Hernquist 2003 star formation) with
``Winds.model`` set to ``ezw`` (Huang et al. 2019 eqs. 24-26) or ``vzw`` (Oppenheimer & Davé 2006),
or ``none`` for the reference, and every other wind parameter at the paper's value (decoupling
for 1.95e10 yr / v_w or below a tenth of the star-formation threshold density).

The galaxy mass of eq. 26 comes from the on-the-fly friends-of-friends of the run, on the disc's
own gas and stars (the halo is a fixed potential, without particles): ``Winds.linking_length``
= 1 kpc, which links every star-forming particle of the disc into one group (the particle
separation is ~0.8 kpc at the star-formation threshold for 4000 particles, less for more). The
galaxy mass is therefore the disc's baryonic mass, ~10^10 Msun, not the galaxy plus the inner
halo that Huang et al.'s FoF over dark matter too would find: sigma ~ 25 km/s, eta ~ 18 (ezw)
and 6 (vzw), so these winds are much stronger than a Milky-Way-mass galaxy would drive in a
cosmological run.

Usage::

    python tools/validation/disc_winds.py run MODEL [--n-gas 10000] [--t-end-myr 100]
        [--runs DIR] [--threads N] [--seed S --name NAME]
    python tools/validation/disc_winds.py report [NAME ...] [--runs DIR]
        [--out docs/figures/disc_winds.png]

``run`` writes ``DIR/NAME`` (NAME = MODEL by default; ICs, parameters, the runner's outputs, ``run.json`` with the wall
time); ``report`` measures every run (``DIR/MODEL/metrics.json``, printed as a table) and draws the
SFR, the launched mass against eta times the stellar mass formed, and the gas mass above 1 and
5 kpc against time.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "isolated_disc" / "params.yml"
MYR_IN_CODE = 1e6 * 3.15576e7 / 3.0856775814913673e16   # kpc / (km/s) = 0.978 Gyr
LINK_KPC = 1.0
#: heights [kpc] of the outflow measures; the disc's sech^2 scale height is 0.3 kpc
Z_PLANES = (1.0, 5.0)


def run(model: str, n_gas: int, t_end_myr: float, runs: Path, threads: int, seed: int | None = None,
        name: str | None = None) -> dict:
    from pesph.driver import Simulation
    from pesph.ics.disc import make_isolated_disc
    from pesph.io import write_ic

    d = runs / (name or model)
    d.mkdir(parents=True, exist_ok=True)
    ic = make_isolated_disc(n_gas, seed=3)
    write_ic(d / "disc_ics.hdf5", ic["pos"], ic["vel"], ic["mass"], ic["u"], ids=ic["ids"],
             overwrite=True)
    params = yaml.safe_load(EXAMPLE.read_text())
    t_end = t_end_myr * MYR_IN_CODE
    params["TimeIntegration"]["time_end"] = t_end
    params["Snapshots"]["delta_time"] = t_end / 10
    params["Statistics"] = {"every_n_steps": 1}
    if model != "none":
        params["Winds"] = {"model": model, "linking_length": LINK_KPC}
        if seed is not None:
            params["Winds"]["seed"] = seed
    (d / "params.yml").write_text(yaml.safe_dump(params, sort_keys=False))
    t0 = time.perf_counter()
    sim = Simulation(d / "params.yml", d / "out", progress_stream=io.StringIO(), threads=threads)
    status = sim.run()["status"]
    wall = time.perf_counter() - t0
    sf = next(m for m in sim.modules if m.name == "star_formation")
    out = {"model": model, "name": name or model, "winds_seed": seed, "n_gas": n_gas, "t_end_myr": t_end_myr, "threads": threads,
           "status": status, "wall_s": wall, "steps": int(sim.engine.step_count),
           "stellar_mass_formed": sf.mass_formed, "stellar_mass_formed_var": sf.var_expected,
           "load_average": os.getloadavg()}
    w = next((m for m in sim.modules if m.name == "winds"), None)
    if w is not None:
        diag = sim.engine.module_diagnostics()["winds"]
        out.update({k: float(v) for k, v in diag.items()})
        out.update(wind_mass_expected=w.mass_expected, wind_mass_var=w.var_expected,
                   n_fof=w.n_fof)
    (d / "run.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))
    return out


def _snapshots(d: Path):
    import h5py

    for path in sorted((d / "out").glob("snapshot_*.hdf5")):
        with h5py.File(path, "r") as f:
            t = float(np.ravel(f["Header"].attrs["Time"])[0])
            gas = {k: f["PartType0"][k][()] for k in f["PartType0"]}
            stars = ({k: f["PartType4"][k][()] for k in ("Masses", "Coordinates", "Velocities")}
                     if "PartType4" in f else None)
        yield t, gas, stars


def measure(d: Path) -> dict:
    """Per snapshot: SFR, gas mass above each plane and its outflow rate through it, wind
    fields; at the end: launched mass against eta times the stellar mass, conservation."""
    import csv

    from pesph.subgrid.winds import mass_loading, velocity_dispersion

    info = json.loads((d / "run.json").read_text())
    with open(d / "out" / "statistics.csv") as f:
        rows = list(csv.DictReader(f))
    series = []
    m0 = lz0 = p0 = None
    for t, gas, stars in _snapshots(d):
        x, v, m = gas["Coordinates"], gas["Velocities"], gas["Masses"]
        if stars is not None:
            x = np.concatenate([x, stars["Coordinates"]])
            v = np.concatenate([v, stars["Velocities"]])
            mall = np.concatenate([m, stars["Masses"]])
        else:
            mall = m
        lz = float(np.sum(mall * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])))
        p = np.sum(mall[:, None] * v, axis=0)
        if m0 is None:
            m0, lz0, p0 = float(mall.sum()), lz, p
        z, vz = gas["Coordinates"][:, 2], gas["Velocities"][:, 2]
        row = {"t_myr": t / MYR_IN_CODE, "sfr_msun_yr": float(gas["StarFormationRate"].sum()),
               "m_gas": float(m.sum()), "m_stars": float(stars["Masses"].sum()) if stars else 0.0,
               "rel_mass_change": float(mall.sum()) / m0 - 1.0, "rel_lz_change": lz / lz0 - 1.0,
               "momentum_change": float(np.linalg.norm(p - p0))}
        wind = gas["WindFlag"] > 0 if "WindFlag" in gas else np.zeros(len(m), bool)
        for zp in Z_PLANES:
            above = np.abs(z) > zp
            row[f"m_above_{zp:g}kpc"] = float(m[above].sum())
            row[f"m_wind_above_{zp:g}kpc"] = float(m[above & wind].sum())
            # outflow rate through the two planes |z| = zp: the mass flux of a slab of
            # half-width dz around them, sum m v_z sign(z) / (2 dz), code mass / code time;
            # of all gas and of the gas that was ever launched
            dz = 0.25 * zp
            slab = np.abs(np.abs(z) - zp) < dz
            for key, sel in (("", slab), ("wind_", slab & wind)):
                flux = np.sum(m[sel] * vz[sel] * np.sign(z[sel])) / (2 * dz)
                row[f"{key}outflow_{zp:g}kpc_msun_yr"] = float(flux * 1e10 * MYR_IN_CODE / 1e6)
        if "WindFlag" in gas:
            row["m_ever_wind"] = float(m[wind].sum())
            row["n_decoupled"] = int(np.count_nonzero(gas["DelayTime"] > 0))
            sfg = gas["StarFormationRate"] > 0
            if sfg.any():
                row["m_gal_median"] = float(np.median(gas["GalaxyMass"][sfg]))
        series.append(row)
    out = {**info, "series": series}
    if "mass_launched" in info:
        # eta(t) from the median FoF mass of the star-forming gas at each snapshot (H19 eqs. 26
        # and the ezw / vzw eta), interpolated in time: the disc loses gas to the winds, its
        # galaxy mass drops and eta grows, so the launched mass is compared with the integral
        # of eta(t) dM_*(t) over the stellar mass formed (statistics.csv, every step)
        snap = [r for r in series if "m_gal_median" in r]
        t_s = np.array([r["t_myr"] for r in snap])
        eta_s = mass_loading(velocity_dispersion(np.array([r["m_gal_median"] for r in snap])
                                                 * 1e10, 1.0), info["model"])
        t = np.array([float(r["time"]) for r in rows]) / MYR_IN_CODE
        formed = np.array([float(r["stellar_mass_formed"]) for r in rows])
        d_formed = np.diff(formed, prepend=0.0)
        eta_t = np.interp(t, t_s, eta_s)
        eta_sf = float(np.sum(eta_t * d_formed))
        launched = info["mass_launched"]
        # the binomial scatter of the launches and of the star formation (eta at its largest)
        err = np.sqrt(info["wind_mass_var"] + np.max(eta_s) ** 2 * info["stellar_mass_formed_var"])
        out.update(eta=[float(eta_s.min()), float(eta_s.max())], eta_sf=eta_sf,
                   launched_over_expected=launched / info["wind_mass_expected"],
                   launched_expected_sigma=float(np.sqrt(info["wind_mass_var"])),
                   launched_over_eta_sf=launched / eta_sf, eta_sf_sigma=float(err),
                   recoupled_by_density=info["n_recoupled"] - info["n_recoupled_time"])
        out["wind_launched_cumulative"] = [[float(t[k]), float(rows[k]["wind_mass_launched"]),
                                            float(np.sum(eta_t[:k + 1] * d_formed[:k + 1]))]
                                           for k in range(0, len(rows), 10)]
    (d / "metrics.json").write_text(json.dumps(out, indent=1))
    return out


def report(models, runs: Path, out: Path | None) -> None:
    results = {m: measure(runs / m) for m in models if (runs / m / "run.json").exists()}
    for m, r in results.items():
        print(f"\n{m}: N_gas {r['n_gas']}, {r['t_end_myr']:g} Myr, {r['steps']} steps, "
              f"{r['wall_s']:.0f} s on {r['threads']} thread(s), load {r['load_average'][0]:.1f}")
        if "mass_launched" in r:
            print(f"  launched {r['mass_launched']:.4f} (x1e10 Msun) = {r['launched_over_expected']:.3f} "
                  f"x expected (+-{r['launched_expected_sigma'] / r['wind_mass_expected']:.3f}); "
                  f"eta {r['eta'][0]:.1f}-{r['eta'][1]:.1f}, integral of eta dM_* {r['eta_sf']:.4f} "
                  f"(stellar mass formed {r['stellar_mass_formed']:.4f}): ratio "
                  f"{r['launched_over_eta_sf']:.3f} (+-{r['eta_sf_sigma'] / r['eta_sf']:.3f}); recoupled "
                  f"{r['n_recoupled']:.0f} of {r['n_launched']:.0f} launches "
                  f"({r['n_recoupled_time']:.0f} on time, {r['recoupled_by_density']:.0f} on density)")
        print("  masses in 1e10 Msun (all gas / gas ever launched), outflow rates in Msun/yr")
        print("  t [Myr]  SFR [Msun/yr]  M(|z|>1 kpc)     M(|z|>5 kpc)     outflow(1 kpc)  "
              "outflow(5 kpc)  dM/M      dLz/Lz")
        for s in r["series"]:
            print(f"  {s['t_myr']:7.1f}  {s['sfr_msun_yr']:12.2f}  {s['m_above_1kpc']:.4f}/"
                  f"{s['m_wind_above_1kpc']:.4f}  {s['m_above_5kpc']:.4f}/{s['m_wind_above_5kpc']:.4f}"
                  f"  {s['outflow_1kpc_msun_yr']:6.1f}/{s['wind_outflow_1kpc_msun_yr']:6.1f}  "
                  f"{s['outflow_5kpc_msun_yr']:5.1f}/{s['wind_outflow_5kpc_msun_yr']:5.1f}  "
                  f"{s['rel_mass_change']:8.1e}  {s['rel_lz_change']:8.1e}")
    if out is None or not results:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for k, (m, r) in enumerate(results.items()):
        col = f"C{k}"
        ser = r["series"][1:]   # (the SFR of the initial snapshot is not computed yet)
        t = [s["t_myr"] for s in ser]
        ax[0].plot(t, [s["sfr_msun_yr"] for s in ser], "o-", color=col, label=m)
        ax[2].plot(t, [s["m_above_1kpc"] * 1e10 for s in ser], "o-", color=col,
                   label=f"{m}, |z| > 1 kpc")
        ax[2].plot(t, [s["m_above_5kpc"] * 1e10 if s["m_above_5kpc"] > 0 else np.nan
                       for s in ser], "s--", color=col, label=f"{m}, |z| > 5 kpc")
        if "wind_launched_cumulative" in r:
            c = np.array(r["wind_launched_cumulative"])
            ax[1].plot(c[:, 0], c[:, 1] * 1e10, "-", color=col, label=f"{m}: launched")
            ax[1].plot(c[:, 0], c[:, 2] * 1e10, ":", color=col,
                       label=f"{m}: integral of eta dM_* (eta {r['eta'][0]:.0f}-{r['eta'][1]:.0f})")
    ax[0].set(xlabel="t [Myr]", ylabel="SFR [Msun/yr]")
    ax[1].set(xlabel="t [Myr]", ylabel="mass [Msun]")
    ax[2].set(xlabel="t [Myr]", ylabel="gas mass above the plane [Msun]", yscale="log")
    for a in ax:
        a.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("model", choices=("ezw", "vzw", "none"))
    r.add_argument("--n-gas", type=int, default=10000)
    r.add_argument("--t-end-myr", type=float, default=100.0)
    r.add_argument("--runs", type=Path, default=Path("runs/disc_winds"))
    r.add_argument("--threads", type=int, default=1)
    r.add_argument("--seed", type=int, default=None, help="Winds.seed (default: the section's)")
    r.add_argument("--name", default=None, help="run directory name under --runs (default MODEL)")
    f = sub.add_parser("report")
    f.add_argument("models", nargs="*", default=["none", "ezw", "vzw"],
                   help="run names (directories under --runs)")
    f.add_argument("--runs", type=Path, default=Path("runs/disc_winds"))
    f.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.cmd == "run":
        run(args.model, args.n_gas, args.t_end_myr, args.runs, args.threads, args.seed, args.name)
    else:
        report(args.models, args.runs, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
