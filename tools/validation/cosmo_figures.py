#!/usr/bin/env python
"""Figures and numbers of docs/validation-cosmo-runs.md from the runs of tools/validation/cosmo_runs.sh.

    PYTHONPATH=src .venv/bin/python tools/validation/cosmo_figures.py [--runs runs] [--figures docs/figures]

Writes, for whatever runs exist under --runs (missing ones are skipped):

* ``cosmo_gas_<run>.png``: projected gas density (whole box, mass-weighted, log) and the
  mass-weighted density-temperature diagram of the last snapshot of each adiabatic run;
* ``cosmo_hmf_dm48.png``: FoF (b = 0.2) mass function of the DM-only box vs Sheth-Tormen and
  Tinker (2008) from colossus;
* ``cosmo_power_dm48.png``: P(k) of the ICs and of z = 0 vs linear theory (scaled by D1^2);
* ``cosmo_igm_trho.png``: IGM temperature-density diagram of the cooling run with the fitted
  T = T0 Delta^(gamma_eos - 1) of the low-density gas;
* ``docs/figures/cosmo_validation.json``: the measured numbers (wall times, steps, fits).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import math
import os
import re
import sys

import h5py
import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ADIABATIC = ["adiabatic_2x32_desph", "adiabatic_2x32_pesph", "adiabatic_2x32_pesph-cd10-ac",
             "adiabatic_2x32_pesph-cd10-ac-conv", "adiabatic_2x32_pesph-cd10-conv-noac"]


def last_snapshot(run_dir):
    snaps = sorted(glob.glob(os.path.join(run_dir, "snapshot_*.hdf5")))
    return snaps[-1] if snaps else None


def read_gas(path):
    with h5py.File(path, "r") as f:
        hdr = dict(f["Header"].attrs)
        g = f["PartType0"]
        out = {k: g[k][...] for k in ("Coordinates", "Masses", "Density", "Temperature", "PressureDensity")
               if k in g}
    # Temperature at the kernel density (H19 sec. 4.2; what the cooling hook uses): the snapshot's
    # Temperature is from the scheme's thermodynamic density, which for PESPH is the entropy-weighted
    # rhobar; a cold particle next to hot ones has rhobar >> rho (up to ~170 x measured), which
    # inflates its u = A rhobar^(gamma-1)/(gamma-1). T_kernel = T (rho/rhobar)^(gamma-1) (DESPH: equal).
    if "PressureDensity" in out and "Temperature" in out:
        gamma = 5.0 / 3.0
        out["TemperatureScheme"] = out["Temperature"]
        out["Temperature"] = out["Temperature"] * (out["Density"] / out["PressureDensity"]) ** (gamma - 1.0)
    return out, hdr


def run_info(run_dir):
    """Wall time, steps, particle updates from timings_summary.json (or timings.csv if running)."""
    info = {"run": os.path.basename(run_dir)}
    summ = os.path.join(run_dir, "timings_summary.json")
    if os.path.exists(summ):
        s = json.load(open(summ))
        info.update(status=s["status"], steps=s["steps"], wall_s=s["wall_seconds"],
                    particle_updates=s["particle_updates"], n_particles=s["n_particles"],
                    threads=s["threads"],
                    phases_s={k: round(v["seconds"], 2) for k, v in s["phases"].items()})
    tim = os.path.join(run_dir, "timings.csv")
    if os.path.exists(tim):
        rows = list(csv.DictReader(open(tim)))
        if rows:
            info["last_a"] = float(rows[-1]["time"])
            info["last_z"] = 1.0 / info["last_a"] - 1.0
            if "steps" not in info:
                info.update(status="running", steps=int(rows[-1]["step"]),
                            wall_s=sum(float(r["wall"]) for r in rows),
                            particle_updates=sum(int(r["n_active"]) for r in rows))
    timef = run_dir + ".time"
    if os.path.exists(timef):
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", open(timef).read())
        if m:
            info["max_rss_mb"] = int(m.group(1)) / 1024
    return info


def gas_figure(run_dir, out_png, snap=None):
    snap = snap or last_snapshot(run_dir)
    if snap is None or not os.path.exists(snap):
        return None
    gas, hdr = read_gas(snap)
    box = float(np.atleast_1d(hdr["BoxSize"])[0])
    z = float(hdr.get("Redshift", 0.0))
    pos, m = gas["Coordinates"], gas["Masses"]
    mean_rho = m.sum() / box**3
    delta = gas["Density"] / mean_rho
    T = gas["Temperature"]
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10.5, 4.6))
    n_pix = 128
    img, _, _ = np.histogram2d(pos[:, 0], pos[:, 1], bins=n_pix, range=[[0, box], [0, box]], weights=m)
    try:
        from scipy.ndimage import gaussian_filter

        img = gaussian_filter(img, 1.0, mode="wrap")
    except ImportError:
        pass
    img /= img.mean()
    im = ax0.imshow(np.log10(np.maximum(img, 1e-2)).T, origin="lower", extent=[0, box / 1e3, 0, box / 1e3],
                    cmap="magma", vmin=-1, vmax=2.5)
    fig.colorbar(im, ax=ax0, label=r"log$_{10}$ $\Sigma_{\rm gas}/\langle\Sigma\rangle$")
    ax0.set_xlabel("x [Mpc/h]")
    ax0.set_ylabel("y [Mpc/h]")
    ax0.set_title(f"{os.path.basename(run_dir)}  z = {z:.2f}")
    H, xe, ye = np.histogram2d(np.log10(delta), np.log10(np.maximum(T, 1e-2)), bins=[120, 120],
                               range=[[-1.5, 4.5], [-2, 8]], weights=m)
    H = np.where(H > 0, H / H.sum(), np.nan)
    im = ax1.pcolormesh(xe, ye, np.log10(H).T, cmap="viridis", shading="auto")
    fig.colorbar(im, ax=ax1, label="log$_{10}$ mass fraction")
    ax1.set_xlabel(r"log$_{10}$ $\rho_{\rm gas}/\langle\rho_{\rm gas}\rangle$")
    ax1.set_ylabel("log$_{10}$ T [K]")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    hot = T > 1e5
    return {"snapshot": snap, "z": z, "n_gas": int(len(m)),
            "mass_fraction_T_gt_1e5K": float(m[hot].sum() / m.sum()),
            "mass_fraction_T_gt_1e7K": float(m[T > 1e7].sum() / m.sum()),
            "mass_weighted_mean_T": float((m * T).sum() / m.sum()),
            "max_overdensity": float(delta.max()),
            "mass_fraction_delta_gt_1e3": float(m[delta > 1e3].sum() / m.sum())}


def warren_corrected(snapshot, edges, min_members=20, b=0.2):
    """FoF of the snapshot with the Warren et al. (2006) correction M -> M (1 - N^-0.6)."""
    from pesph.analysis.fof import friends_of_friends

    with h5py.File(snapshot, "r") as f:
        hdr = dict(f["Header"].attrs)
        pos = np.concatenate([f[t]["Coordinates"][...] for t in ("PartType0", "PartType1") if t in f])
        mass = np.concatenate([f[t]["Masses"][...] for t in ("PartType0", "PartType1") if t in f])
    box = float(np.atleast_1d(hdr["BoxSize"])[0])
    cat = friends_of_friends(pos, box, b=b, mass=mass, min_members=min_members)
    m = cat.mass * 1e10 * (1.0 - cat.count.astype(float) ** -0.6)
    cnt, _ = np.histogram(np.log10(m), bins=edges)
    vol = (box / 1e3) ** 3
    dlog = np.diff(edges)
    return cnt, cnt / vol / dlog, np.sqrt(np.maximum(cnt, 1)) / vol / dlog


def preset_comparison(runs, out_png, snap_name="snapshot_0003.hdf5"):
    """Mass-weighted PDFs of T and of rho/<rho> of the gas in the three presets at one redshift."""
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4))
    out = {}
    for name, col in zip(ADIABATIC, ("C0", "C3", "C2", "C1", "C4")):
        snap = os.path.join(runs, name, snap_name)
        if not os.path.exists(snap):
            continue
        gas, hdr = read_gas(snap)
        box = float(np.atleast_1d(hdr["BoxSize"])[0])
        m = gas["Masses"]
        delta = gas["Density"] / (m.sum() / box**3)
        T = np.maximum(gas["Temperature"], 1e-3)
        z = float(hdr["Redshift"])
        lab = f"{name.replace('adiabatic_2x32_', '')} (z={z:.2f})"
        bins = np.linspace(-3, 8, 111)
        h, e = np.histogram(np.log10(T), bins=bins, weights=m / m.sum())
        ax0.step(e[1:], h / np.diff(e), color=col, label=lab)
        bins = np.linspace(-1.5, 4.5, 121)
        h, e = np.histogram(np.log10(delta), bins=bins, weights=m / m.sum())
        ax1.step(e[1:], h / np.diff(e), color=col, label=lab)
        Ts = gas.get("TemperatureScheme", T)
        out[name] = {"z": z, "mass_fraction_T_gt_1e5K": float(m[T > 1e5].sum() / m.sum()),
                     "mass_fraction_T_gt_1e5K_scheme_density": float(m[Ts > 1e5].sum() / m.sum()),
                     "median_T_at_mean_density": float(np.median(T[np.abs(np.log10(delta)) < 0.2])),
                     "mass_fraction_T_gt_1e6K": float(m[T > 1e6].sum() / m.sum()),
                     "mass_weighted_mean_T": float((m * T).sum() / m.sum()),
                     "mass_fraction_delta_gt_100": float(m[delta > 100].sum() / m.sum()),
                     "mass_fraction_delta_gt_1e3": float(m[delta > 1e3].sum() / m.sum()),
                     "max_overdensity": float(delta.max()),
                     "median_T_hot_dense": float(np.median(T[delta > 100])) if np.any(delta > 100) else None}
    if not out:
        plt.close(fig)
        return None
    ax0.set_xlabel("log$_{10}$ T [K]")
    ax0.set_ylabel("dm/m / dlog T")
    ax0.set_yscale("log")
    ax0.set_ylim(1e-3, 2)
    ax1.set_xlabel(r"log$_{10}$ $\rho_{\rm gas}/\langle\rho_{\rm gas}\rangle$")
    ax1.set_ylabel("dm/m / dlog rho")
    ax1.set_yscale("log")
    ax1.set_ylim(1e-4, 3)
    ax0.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out


def hmf_figure(json_path, out_png):
    if not os.path.exists(json_path):
        return None
    r = json.load(open(json_path))
    lm = np.asarray(r["log10_m"])
    n = np.asarray(r["dn_dlog10m"])
    err = np.asarray(r["error"])
    cnt = np.asarray(r["count"])
    ok = cnt > 0
    fig, (ax, axr) = plt.subplots(2, 1, figsize=(5.5, 6), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.3]})
    M = 10**lm
    ax.errorbar(M[ok], n[ok], yerr=err[ok], fmt="ko", label=f"FoF b=0.2 ({int(cnt.sum())} groups)")
    wc = None
    if "log10_m_edges" in r or "edges" in r:
        edges = np.asarray(r.get("log10_m_edges", r.get("edges")))
    else:
        d = np.diff(lm).mean()
        edges = np.concatenate([lm - d / 2, [lm[-1] + d / 2]])
    try:
        cnt_w, n_w, e_w = warren_corrected(r["snapshot"], edges)
        okw = cnt_w > 0
        ax.errorbar(M[okw] * 1.03, n_w[okw], yerr=e_w[okw], fmt="s", mfc="none", color="0.4",
                    label="FoF, Warren+06 corrected M(1-N^-0.6)")
        wc = {"count": cnt_w.tolist(), "dn_dlog10m": n_w.tolist()}
    except Exception as exc:  # noqa: BLE001 - the corrected points are optional
        print("warren correction skipped:", exc)
    styles = {"sheth_tormen": ("C0", "-", "Sheth-Tormen (pesph, EH98)"),
              "sheth99": ("C1", "--", "Sheth-Tormen 1999 (colossus, fof)"),
              "tinker08": ("C2", ":", "Tinker 2008 (colossus, 200m)")}
    ratios = {}
    for k, v in r["models"].items():
        v = np.asarray(v)
        c, ls, lab = styles.get(k, ("C3", "-.", k))
        ax.plot(M, v, color=c, ls=ls, label=lab)
        axr.plot(M[ok], n[ok] / v[ok], color=c, ls=ls, marker="o", ms=3)
        ratios[k] = (n[ok] / v[ok]).tolist()
        if wc is not None:
            nw = np.asarray(wc["dn_dlog10m"])
            okw = nw > 0
            axr.plot(M[okw] * 1.03, nw[okw] / v[okw], color=c, ls="none", marker="s", mfc="none", ms=3)
            wc.setdefault("ratio_to_models", {})[k] = (nw / v).tolist()
    axr.axhline(1, color="k", lw=0.5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylabel(r"dn/dlog$_{10}$M [(Mpc/h)$^{-3}$]")
    axr.set_ylabel("measured / model")
    axr.set_xlabel("M [Msun/h]")
    axr.set_ylim(0, 2)
    ax.set_title(f"DM-only 48^3, 50 Mpc/h, z = {r['redshift']:.2f}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return {"json": json_path, "z": r["redshift"], "n_groups": int(cnt.sum()),
            "log10_m": lm[ok].tolist(), "count": cnt[ok].tolist(), "ratio_to_models": ratios,
            "warren_corrected": wc}


def power_figure(final_json, ics_json, out_png):
    if not os.path.exists(final_json):
        return None
    fig, (ax, axr) = plt.subplots(2, 1, figsize=(5.5, 6), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.3]})
    out = {}
    for path, col, tag in ((ics_json, "C0", "ICs"), (final_json, "C3", "final")):
        if not os.path.exists(path):
            continue
        r = json.load(open(path))
        k, P, lin, nm = map(np.asarray, (r["k_h_mpc"], r["power_mpc3_h3"], r["linear_theory"], r["n_modes"]))
        k_ny = math.pi * 48 / (r["box_size_kpc_h"] / 1e3)
        keep = k < 1.5 * k_ny
        k, P, lin, nm = k[keep], P[keep], lin[keep], nm[keep]
        z = r["redshift"]
        ax.loglog(k, P, "o", color=col, ms=4, label=f"{tag} z={z:.2f} measured")
        ax.loglog(k, lin, "-", color=col, lw=1, label=f"linear z={z:.2f}")
        axr.semilogx(k, P / lin, "o-", color=col, ms=3)
        low = k < 0.5 * k_ny
        q = k < 0.35
        out[tag] = {"z": z, "k": k.tolist(), "ratio_to_linear": (P / lin).tolist(), "n_modes": nm.tolist(),
                    "k_nyquist_particles": k_ny,
                    "modes_weighted_ratio_k_lt_0.35": float(np.sum(nm[q] * (P / lin)[q]) / np.sum(nm[q])),
                    "n_modes_k_lt_0.35": int(nm[q].sum()),
                    "modes_weighted_ratio_k_lt_half_nyquist": float(np.sum(nm[low] * (P / lin)[low]) / np.sum(nm[low]))}
        axr.axvline(k_ny, color="0.5", ls=":", lw=1)
    axr.axhline(1, color="k", lw=0.5)
    ax.axvline(k_ny, color="0.5", ls=":", lw=1, label="particle Nyquist")
    ax.set_ylabel(r"P(k) [(Mpc/h)$^3$]")
    axr.set_ylabel("P / P_lin")
    axr.set_xlabel("k [h/Mpc]")
    axr.set_yscale("log")
    axr.set_ylim(0.5, 50)
    from matplotlib.ticker import NullFormatter

    for a_ in (ax, axr):
        a_.xaxis.set_minor_formatter(NullFormatter())
    ax.legend(fontsize=8)
    ax.set_title("DM-only 48^3, 50 Mpc/h (128^3 CIC mesh)")
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out


def fit_trho(delta, T, m, lo=-1.0, hi=0.5, T_max=1e5):
    """Median log T in 0.1-dex bins of log Delta over [lo, hi] (T < T_max), straight-line fit."""
    ld, lT = np.log10(delta), np.log10(np.maximum(T, 1.0))
    sel = (ld > lo) & (ld < hi) & (T < T_max)
    edges = np.arange(lo, hi + 1e-9, 0.1)
    xc, yc = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        s = sel & (ld >= a) & (ld < b)
        if s.sum() >= 10:
            xc.append(0.5 * (a + b))
            yc.append(np.median(lT[s]))
    if len(xc) < 3:
        return None
    slope, icpt = np.polyfit(xc, yc, 1)
    return {"gamma_minus_1": float(slope), "T0_K": float(10**icpt), "bins_log_delta": xc,
            "median_log_T": [float(y) for y in yc], "n_particles_in_fit": int(sel.sum()),
            "range_log_delta": [lo, hi], "T_max": T_max}


def igm_figure(run_dir, out_png):
    snaps = sorted(glob.glob(os.path.join(run_dir, "snapshot_*.hdf5")))
    if not snaps:
        return None
    res = {}
    show = snaps[-2:] if len(snaps) >= 2 else snaps
    fig, axes = plt.subplots(1, len(show), figsize=(5.2 * len(show), 4.5), squeeze=False)
    for ax, snap in zip(axes[0], show):
        gas, hdr = read_gas(snap)
        z = float(hdr["Redshift"])
        box = float(np.atleast_1d(hdr["BoxSize"])[0])
        m = gas["Masses"]
        delta = gas["Density"] / (m.sum() / box**3)
        T = gas["Temperature"]
        H, xe, ye = np.histogram2d(np.log10(delta), np.log10(np.maximum(T, 1.0)), bins=[100, 100],
                                   range=[[-1.5, 4.0], [2.5, 7.5]], weights=m)
        H = np.where(H > 0, H / H.sum(), np.nan)
        im = ax.pcolormesh(xe, ye, np.log10(H).T, cmap="viridis", shading="auto")
        fig.colorbar(im, ax=ax, label="log$_{10}$ mass fraction")
        fit = fit_trho(delta, T, m)
        if fit is not None:
            x = np.linspace(-1.5, 1.5, 10)
            ax.plot(fit["bins_log_delta"], fit["median_log_T"], "w.", ms=5)
            ax.plot(x, math.log10(fit["T0_K"]) + fit["gamma_minus_1"] * x, "r-", lw=1,
                    label=f"T0 = {fit['T0_K']:.3g} K, slope {fit['gamma_minus_1']:.2f}")
            ax.legend(fontsize=8, loc="upper left")
        ax.set_xlabel(r"log$_{10}$ $\rho_{\rm gas}/\langle\rho_{\rm gas}\rangle$")
        ax.set_ylabel("log$_{10}$ T [K]")
        ax.set_title(f"{os.path.basename(run_dir)}  z = {z:.2f}")
        res[f"z={z:.2f}"] = {"snapshot": snap, "fit": fit,
                             "median_T_at_mean_density_K": float(np.median(T[np.abs(np.log10(delta)) < 0.1]))
                             if np.any(np.abs(np.log10(delta)) < 0.1) else None,
                             "mass_fraction_T_lt_1e5_delta_lt_10": float(m[(T < 1e5) & (delta < 10)].sum() / m.sum())}
    for snap in snaps:  # the fit at every output redshift
        gas, hdr = read_gas(snap)
        z = float(hdr["Redshift"])
        if f"z={z:.2f}" in res:
            continue
        box = float(np.atleast_1d(hdr["BoxSize"])[0])
        m = gas["Masses"]
        res[f"z={z:.2f}"] = {"snapshot": snap, "fit": fit_trho(gas["Density"] / (m.sum() / box**3),
                                                                gas["Temperature"], m)}
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return res


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", default="runs")
    p.add_argument("--figures", default="docs/figures")
    a = p.parse_args(argv)
    os.makedirs(a.figures, exist_ok=True)
    result = {"runs": {}, "gas": {}}
    for name in ADIABATIC + ["dmonly_48", "dmonly_64_aborted", "cooling_2x32_desph", "adiabatic_2x64_desph"]:
        d = os.path.join(a.runs, name)
        if os.path.isdir(d):
            result["runs"][name] = run_info(d)
    for name in ADIABATIC:
        d = os.path.join(a.runs, name)
        if os.path.isdir(d):
            tag = name.replace("adiabatic_2x32_", "")
            r = gas_figure(d, os.path.join(a.figures, f"cosmo_gas_{tag}.png"))
            if r:
                result["gas"][name] = r
            # common redshift of all presets: z = 1 (snapshot 3 of adiabatic_2x32.yml)
            r1 = gas_figure(d, os.path.join(a.figures, f"cosmo_gas_{tag}_z1.png"),
                            os.path.join(d, "snapshot_0003.hdf5"))
            if r1:
                result["gas"][name + "@z1"] = r1
    result["preset_comparison_z1"] = preset_comparison(a.runs, os.path.join(a.figures, "cosmo_presets_z1.png"))
    dm = os.path.join(a.runs, "dmonly_48")
    result["hmf"] = hmf_figure(os.path.join(dm, "hmf.json"), os.path.join(a.figures, "cosmo_hmf_dm48.png"))
    result["power"] = power_figure(os.path.join(dm, "power_final.json"), os.path.join(dm, "power_ics.json"),
                                   os.path.join(a.figures, "cosmo_power_dm48.png"))
    result["igm"] = igm_figure(os.path.join(a.runs, "cooling_2x32_desph"),
                               os.path.join(a.figures, "cosmo_igm_trho.png"))
    out = os.path.join(a.figures, "cosmo_validation.json")
    with open(out, "w") as fh:
        json.dump(result, fh, indent=1)
    print(json.dumps({k: v for k, v in result.items()}, indent=1)[:6000])
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
