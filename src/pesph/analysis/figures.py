"""The figures of Huang et al. (2019) §5-6 for any set of runs (``pesph figures NAME RUN...``).

Each figure function takes runs (:class:`Run`: a label and its snapshots in time order), draws a
PNG and returns its numbers, which :func:`make_figure` writes as JSON and CSV beside it:

* ``phases``: mass fractions of the five baryon phases vs z (H19 Fig. 11), the
  density-temperature diagram of each run's last output with the phase cuts (Fig. 10) and, when
  the gas has a metallicity field, the mass-weighted metallicity in that plane (Fig. 13);
* ``smhm``: stellar mass of central galaxies vs halo mass, medians and 95 % envelopes (Fig. 5);
* ``hotfraction``: hot (T > 5e5 K) gas fraction of haloes vs mass with running medians (Fig. 6);
* ``gsmf``: galaxy stellar mass functions at the outputs nearest z = 0, 1, 2, 4 against Baldry
  et al. (2012), Li & White (2009) and Tomczak et al. (2014), with the line of half the
  resolution limit, 32 initial gas particle masses (Fig. 9);
* ``accretion``: global accretion rates by mode vs z (Fig. 7, from consecutive outputs;
  :mod:`pesph.analysis.accretion`) and the fraction of each mode vs host halo mass over the
  intervals ending nearest z = 0, 1, 2 (Figs. 7-8, bottom);
* ``sfrd``: cosmic star-formation-rate density vs z, total and from the gas inside SO haloes
  split by M_vir, against Madau & Dickinson (2014) (Fig. C1);
* ``projection``: the projected gas density of each run's last output around the most massive
  halo (or the box centre, or a given point) rendered with the run's SPH kernel (Fig. 4;
  :mod:`pesph.analysis.projection`); the images go to projection.hdf5;
* ``scaling``: sSFR, gas fraction and SFR-weighted oxygen metallicity of galaxies vs M* at the
  outputs nearest z = 0, 1, 2, 4 (one row each), medians and 95 % envelopes (Figs. E1-E4;
  galaxies without gas get sSFR = 1e-3 / Gyr as in Fig. E1, gas fractions exclude
  non-star-forming galaxies as in Fig. E3).

Runs are labelled by their preset (``Run.preset`` of the snapshots, else ``Hydro.preset``), or by their directory
when two runs share one.
"""

from __future__ import annotations

import csv
import json
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pesph.analysis.phases import PHASE_NAMES, T_PHASE, delta_threshold, phase_fractions
from pesph.analysis.snapshot_data import X_HYDROGEN, load_snapshot, read_header
from pesph.errors import InputError
from pesph.units import M_PROTON, MSUN, KPC

FIGURES = ("phases", "smhm", "hotfraction", "gsmf", "accretion", "sfrd", "scaling", "projection")
#: files a figure writes besides its PNGs (NAME.json and NAME.csv unless said here)
NUMBERS = {"projection": ("json", "csv", "hdf5")}
DATA = Path(__file__).parent / "data" / "observations"
STYLES = ("-", "--", ":", "-.")


#: outputs whose snapshot and catalogues a Run keeps in memory (the accretion figure needs two
#: consecutive ones); older ones are dropped, so a run of many outputs is analysed in the memory
#: of a few
KEEP_OUTPUTS = 3


@dataclass
class Run:
    label: str
    snapshots: list
    max_memory_mb: float | None = None
    scratch_dir: str | None = None     #: where tile files go (default: the system's temp dir)
    _cache: OrderedDict = field(default_factory=OrderedDict, repr=False)
    _headers: dict = field(default_factory=dict, repr=False)

    def _entry(self, path) -> dict:
        if path in self._cache:
            self._cache.move_to_end(path)
        else:
            self._cache[path] = {}
            while len(self._cache) > KEEP_OUTPUTS:
                self._cache.popitem(last=False)
        return self._cache[path]

    def header(self, path):
        """The snapshot's header (redshift, box, counts) without its particles."""
        if path not in self._headers:
            self._headers[path] = read_header(path)
        return self._headers[path]

    def fits(self, path) -> bool:
        """Whether the halo and galaxy finders of one output fit ``max_memory_mb`` in memory
        (otherwise they run on spatial tiles, :mod:`pesph.analysis.tiles`)."""
        from pesph.analysis.galaxies import IN_MEMORY_BYTES
        from pesph.analysis.tiles import memory_bytes

        return sum(self.header(path).counts.values()) * IN_MEMORY_BYTES \
            <= memory_bytes(self.max_memory_mb)

    def snapshot(self, path):
        e = self._entry(path)
        if "snap" not in e:
            e["snap"] = load_snapshot(path, max_memory_mb=self.max_memory_mb)
        return e["snap"]

    def haloes(self, path):
        """SO haloes of one output (computed once while the output is kept)."""
        e = self._entry(path)
        if "haloes" not in e:
            from pesph.analysis.haloes import find_haloes, find_haloes_file

            e["haloes"] = (find_haloes(self.snapshot(path)) if self.fits(path) else
                           find_haloes_file(path, max_memory_mb=self.max_memory_mb,
                                            scratch_dir=self.scratch_dir))
        return e["haloes"]

    def catalogues(self, path, whole: bool = False):
        """(snapshot, haloes, galaxies) of one output (computed once while it is kept); the
        snapshot is its header when the output does not fit the memory bound, unless
        ``whole``."""
        e = self._entry(path)
        if "cat" not in e:
            from pesph.analysis.galaxies import find_galaxies, find_galaxies_file

            haloes = self.haloes(path)
            if self.fits(path):
                snap = self.snapshot(path)
                e["cat"] = (snap, haloes, find_galaxies(snap, haloes=haloes))
            else:
                e["cat"] = (self.header(path), haloes, find_galaxies_file(
                    path, haloes=haloes, max_memory_mb=self.max_memory_mb,
                    scratch_dir=self.scratch_dir))
        if whole and not self.fits(path):
            return (self.snapshot(path),) + e["cat"][1:]
        return e["cat"]

    def gas_sfr(self, path):
        """Total SFR of the gas [Msun/yr] (None without StarFormationRate), streamed when the
        output does not fit the memory bound."""
        if self.fits(path):
            sfr = self.snapshot(path).gas.extra.get("sfr")
            return None if sfr is None else float(sfr.sum())
        from pesph.analysis.snapshot_data import iter_chunks

        total = 0.0
        for chunk in iter_chunks(path, "gas", self.max_memory_mb):
            if "sfr" not in chunk.gas.extra:
                return None
            total += float(chunk.gas.extra["sfr"].sum())
        return total


def find_runs(paths, max_memory_mb: float | None = None) -> list[Run]:
    """Runs from directories (their ``snapshot_*.hdf5``, searched recursively) or snapshot files."""
    runs = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            snaps = sorted(str(s) for s in p.rglob("*.hdf5")
                           if not s.name.endswith(("_haloes.hdf5", "_galaxies.hdf5"))
                           and not s.name.startswith(("restart", "ic", ".")))
        elif p.is_file():
            snaps = [str(p)]
        else:
            raise InputError(f"{p}: no such run directory or snapshot")
        if not snaps:
            raise InputError(f"{p}: no snapshots (*.hdf5) in the run directory")
        snaps = [s for s in snaps if _scale_factor(s) is not None]
        if not snaps:
            raise InputError(f"{p}: no cosmological snapshots (Header/Omega0 > 0)")
        snaps.sort(key=_scale_factor)
        first = read_header(snaps[0])
        runs.append(Run(first.preset or p.name, snaps, max_memory_mb))
    labels = [r.label for r in runs]
    for r, p in zip(runs, paths):
        if labels.count(r.label) > 1:
            r.label = f"{r.label} ({Path(p).name})"
    labels = [r.label for r in runs]
    for k, r in enumerate(runs):
        if labels.count(r.label) > 1:      # the same directory name twice: number them
            r.label = f"{r.label} #{labels[:k].count(r.label) + 1}"
    return runs


def _scale_factor(path):
    """Header/Time of a cosmological snapshot (None for other HDF5 files)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            hd = f["Header"].attrs
            if float(np.ravel(hd.get("Omega0", 0.0))[0]) <= 0 or "PartType0" not in f:
                return None
            return float(np.ravel(hd["Time"])[0])
    except (OSError, KeyError):
        return None


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _running(x, y, bins, lo=2.5, hi=97.5):
    """Median and the central 95 % of y in bins of x (NaN for empty bins)."""
    mid, med, low, high, n = [], [], [], [], []
    for a, b in zip(bins[:-1], bins[1:]):
        s = (x >= a) & (x < b) & np.isfinite(y)
        mid.append(0.5 * (a + b))
        n.append(int(s.sum()))
        if s.any():
            med.append(float(np.median(y[s])))
            low.append(float(np.percentile(y[s], lo)))
            high.append(float(np.percentile(y[s], hi)))
        else:
            med.append(np.nan), low.append(np.nan), high.append(np.nan)
    return {"x": mid, "median": med, "p2.5": low, "p97.5": high, "count": n}


# ---------------------------------------------------------------------------- figures
def fig_phases(runs, out):
    plt = _plt()
    data = {}
    fig, ax = plt.subplots(figsize=(6, 4.5))
    colours = dict(zip(PHASE_NAMES, ("tab:purple", "tab:green", "tab:red", "teal", "brown")))
    for k, run in enumerate(runs):
        zs, fr = [], {p: [] for p in PHASE_NAMES}
        for s in run.snapshots:
            # streamed: one chunk of one output in memory at a time
            f = phase_fractions(s, run.max_memory_mb)
            zs.append(run.header(s).z)
            for p in PHASE_NAMES:
                fr[p].append(f[p])
        data[run.label] = {"z": zs, **fr}
        for p in PHASE_NAMES:
            ax.plot(1 + np.array(zs), fr[p], STYLES[k % 4], color=colours[p],
                    label=p if k == 0 else None)
    ax.set_xscale("log")
    _finish(plt, fig, ax, out / "phases.png", "1 + z", "baryon mass fraction",
            "baryon phases (H19 Fig. 11); " + _styles(runs), 8)
    # the phase diagram of the last output of each run (streamed: mass histograms on fixed
    # edges add up over chunks)
    planes = {run.label: _phase_plane(run.snapshots[-1], run.max_memory_mb) for run in runs}
    fig, axes = plt.subplots(1, len(runs), figsize=(4.5 * len(runs), 4), squeeze=False)
    for ax, run in zip(axes[0], runs):
        hd, pl = run.header(run.snapshots[-1]), planes[run.label]
        m = np.where(pl["mass"] > 0, pl["mass"], np.nan)
        ax.pcolormesh(pl["x"], pl["y"], m.T, cmap="Greys", norm=_lognorm(), shading="flat")
        rho_th = (1 + delta_threshold(hd.Omega_m, hd.Omega_L, hd.z)) * hd.mean_baryon_density()
        nH_th = X_HYDROGEN * rho_th * MSUN / KPC**3 / M_PROTON
        ax.axvline(np.log10(nH_th), ls=":", color="k")
        ax.axhline(np.log10(T_PHASE), ls=":", color="k")
        ax.set_xlabel(r"log$_{10}$ n$_H$ [cm$^{-3}$]")
        ax.set_ylabel(r"log$_{10}$ T [K]")
        ax.set_title(f"{run.label}, z = {hd.z:.2f}", fontsize=9)
        data[run.label]["diagram"] = {"z": hd.z, "nH_threshold": nH_th, "T_threshold": T_PHASE}
    fig.tight_layout()
    fig.savefig(out / "phase_diagram.png", dpi=100)
    plt.close(fig)
    pngs = ["phases.png", "phase_diagram.png"]
    with_z = [r for r in runs if planes[r.label]["metal_mass"] is not None]
    if with_z:
        pngs.append(_metallicity_map(plt, with_z, out, data, planes))
    rows = [(r, z, *(d[p][i] for p in PHASE_NAMES)) for r, d in data.items()
            for i, z in enumerate(d["z"])]
    return data, ["run", "z", *PHASE_NAMES], rows, pngs


#: log10 n_H [cm^-3] and log10 T [K] edges of the phase diagrams (values outside go to the
#: edge bins, so every particle counts)
PLANE_NH, PLANE_T = (-9.0, 4.0), (1.0, 9.5)


def _phase_plane(path, max_memory_mb=None, bins: int = 80) -> dict:
    """Gas mass (and metal mass, when the gas has a metallicity) in bins of log n_H and log T
    of snapshot ``path``, read in chunks (pesph.analysis.snapshot_data.iter_chunks)."""
    from pesph.analysis.snapshot_data import iter_chunks

    xe = np.linspace(*PLANE_NH, bins + 1)
    ye = np.linspace(*PLANE_T, bins + 1)
    mass = np.zeros((bins, bins))
    metal = None
    for chunk in iter_chunks(path, "gas", max_memory_mb, progress=f"phase diagram of {path}"):
        g = chunk.gas
        x = np.clip(np.log10(g.extra["nH"]), xe[0], xe[-1] - 1e-12)
        y = np.clip(np.log10(g.extra["T"]), ye[0], ye[-1] - 1e-12)
        mass += np.histogram2d(x, y, bins=(xe, ye), weights=g.mass)[0]
        if "metallicity" in g.extra:
            mz = np.histogram2d(x, y, bins=(xe, ye), weights=g.mass * g.extra["metallicity"])[0]
            metal = mz if metal is None else metal + mz
    return {"x": xe, "y": ye, "mass": mass, "metal_mass": metal}


def _metallicity_map(plt, runs, out, data, planes) -> str:
    """Mass-weighted mean metal mass fraction in the n_H-T plane (H19 Fig. 13)."""
    fig, axes = plt.subplots(1, len(runs), figsize=(4.8 * len(runs), 4), squeeze=False)
    for ax, run in zip(axes[0], runs):
        hd, pl = run.header(run.snapshots[-1]), planes[run.label]
        xe, ye = pl["x"], pl["y"]
        with np.errstate(divide="ignore", invalid="ignore"):
            logz = np.log10(pl["metal_mass"] / pl["mass"])
        im = ax.pcolormesh(xe, ye, logz.T, cmap="viridis", shading="flat")
        fig.colorbar(im, ax=ax, label=r"log$_{10}$ Z (mass-weighted)")
        ax.set_xlabel(r"log$_{10}$ n$_H$ [cm$^{-3}$]")
        ax.set_ylabel(r"log$_{10}$ T [K]")
        ax.set_title(f"{run.label}, z = {hd.z:.2f}", fontsize=9)
        data[run.label]["metallicity_map"] = {"log_nH_edges": xe.tolist(), "log_T_edges": ye.tolist(),
                                              "log_Z": [[None if not np.isfinite(v) else float(v)
                                                         for v in row] for row in logz]}
    fig.tight_layout()
    fig.savefig(out / "metallicity_map.png", dpi=100)
    plt.close(fig)
    return "metallicity_map.png"


def _finish(plt, fig, ax, path, xlabel, ylabel, title, title_size=9):
    """Labels, legend and the PNG of a one-panel figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=title_size)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _styles(runs) -> str:
    """'<line style> <label>' of every run, for titles."""
    return ", ".join(f"{STYLES[k % 4]} {r.label}" for k, r in enumerate(runs))


def _mass_bins(logm):
    """0.25 dex bins covering log masses (a default pair when there are none)."""
    if not len(logm):
        return np.array([10.0, 11.0])
    return np.arange(np.floor(logm.min() * 4) / 4, logm.max() + 0.26, 0.25)


def _lognorm():
    from matplotlib.colors import LogNorm

    return LogNorm()


def _last_catalogues(runs):
    return [(run, *run.catalogues(run.snapshots[-1])) for run in runs]


def fig_smhm(runs, out):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    data, rows = {}, []
    for k, (run, snap, haloes, gals) in enumerate(_last_catalogues(runs)):
        c = gals.columns
        cen = (c["Central"] == 1) & (c["HostHalo"] >= 0) & (c["MStars"] > 0)
        mh = np.log10(haloes.m_vir[c["HostHalo"][cen]])
        ms = np.log10(c["MStars"][cen])
        bins = _mass_bins(mh)
        r = _running(mh, ms, bins)
        data[run.label] = {"z": snap.z, "log_mhalo": mh.tolist(), "log_mstar": ms.tolist(), "binned": r,
                           "resolution_log_mstar": float(np.log10(64 * gals.attrs["m_gas_initial_msun"]))}
        line, = ax.plot(r["x"], r["median"], STYLES[k % 4], label=f"{run.label} (z = {snap.z:.2f})")
        ax.fill_between(r["x"], r["p2.5"], r["p97.5"], color=line.get_color(), alpha=0.2)
        ax.scatter(mh, ms, s=4, color=line.get_color(), alpha=0.5)
        ax.axhline(data[run.label]["resolution_log_mstar"], ls="--", color="k", lw=0.8)
        rows += [(run.label, snap.z, x, m, lo, hi, n) for x, m, lo, hi, n in
                 zip(r["x"], r["median"], r["p2.5"], r["p97.5"], r["count"])]
    _finish(plt, fig, ax, out / "smhm.png", r"log$_{10}$ M$_{vir}$ [M$_\odot$]",
            r"log$_{10}$ M$_*$ [M$_\odot$] (centrals)", "SMHM: medians, 95 % envelopes (H19 Fig. 5)")
    return data, ["run", "z", "log_mhalo", "median_log_mstar", "p2.5", "p97.5", "count"], rows, ["smhm.png"]


def fig_hotfraction(runs, out):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    data, rows = {}, []
    for k, (run, snap, haloes, gals) in enumerate(_last_catalogues(runs)):
        mh = np.log10(haloes.m_vir) if len(haloes) else np.zeros(0)
        f = haloes.f_hot
        bins = _mass_bins(mh)
        r = _running(mh, f, bins)
        data[run.label] = {"z": snap.z, "log_mhalo": mh.tolist(), "f_hot": f.tolist(), "binned": r}
        pts = ax.scatter(mh, f, s=5, alpha=0.5)
        ax.plot(r["x"], r["median"], STYLES[k % 4], color=pts.get_facecolor()[0],
                label=f"{run.label} (z = {snap.z:.2f})")
        rows += [(run.label, snap.z, x, m, n) for x, m, n in zip(r["x"], r["median"], r["count"])]
    _finish(plt, fig, ax, out / "hotfraction.png", r"log$_{10}$ M$_{vir}$ [M$_\odot$]",
            r"M(T > 5$\times$10$^5$ K) / M$_{baryons}$", "hot gas fraction of haloes (H19 Fig. 6)", 9)
    return data, ["run", "z", "log_mhalo", "median_f_hot", "count"], rows, ["hotfraction.png"]


def observed_gsmf(z: float, h: float) -> dict:
    """Observed GSMFs near redshift z as {label: (log10 M [Msun], log10 Phi [Mpc^-3 dex^-1])},
    converted to the Hubble parameter h (data/observations/PROVENANCE.md)."""
    out = {}
    if z < 0.3:
        b = np.loadtxt(DATA / "baldry2012_gsmf_gama_temet.txt")
        ok = b[:, 2] > 0
        out["Baldry et al. 2012"] = (b[ok, 0] + 2 * np.log10(0.7 / h),
                                     np.log10(b[ok, 2] * 1e-3 * (h / 0.7) ** 3))
        lw = np.loadtxt(DATA / "li_white2009_gsmf_sdss.txt")
        out["Li & White 2009"] = (lw[:, 0] - 2 * np.log10(h), lw[:, 1] + 3 * np.log10(h))
    t = np.loadtxt(DATA / "tomczak2014_gsmf_zfourge.txt")
    edges = [(0.5, 0.75), (0.75, 1.0), (1.0, 1.25), (1.25, 1.5), (1.5, 2.0), (2.0, 2.5), (2.5, 3.0)]
    for j, (lo, hi) in enumerate(edges):
        if lo <= z < hi:
            phi = t[:, 1 + 3 * j]
            ok = phi > -90
            out[f"Tomczak et al. 2014 ({lo}-{hi})"] = (t[ok, 0] + 2 * np.log10(0.7 / h),
                                                       phi[ok] + 3 * np.log10(h / 0.7))
    return out


def fig_gsmf(runs, out, targets=(0.0, 1.0, 2.0, 4.0)):
    plt = _plt()
    fig, axes = plt.subplots(1, len(targets), figsize=(3.6 * len(targets), 3.8), squeeze=False,
                             sharey=True)
    data, rows = {}, []
    for ax, zt in zip(axes[0], targets):
        for k, run in enumerate(runs):
            snap, haloes, gals = run.catalogues(_nearest_output(run, zt))
            ms = gals.columns["MStars"]
            ms = ms[ms > 0]
            vol = (snap.box / 1e3) ** 3                                   # comoving Mpc^3
            bins = np.arange(7.0, 12.6, 0.25)
            n, _ = np.histogram(np.log10(ms), bins=bins)
            phi = n / vol / 0.25
            x = 0.5 * (bins[1:] + bins[:-1])
            ok = n > 0
            ax.errorbar(x[ok], np.log10(phi[ok]), yerr=0.434 / np.sqrt(n[ok]), fmt=STYLES[k % 4],
                        label=f"{run.label} (z = {snap.z:.2f})")
            half_res = np.log10(32 * gals.attrs["m_gas_initial_msun"])
            ax.axvline(half_res, ls=":", color="k", lw=0.8)
            data.setdefault(f"z={zt:g}", {})[run.label] = {
                "z": snap.z, "log_mstar": x.tolist(), "phi": phi.tolist(), "count": n.tolist(),
                "half_resolution_log_mstar": half_res}
            rows += [(run.label, zt, snap.z, xi, p, c) for xi, p, c in zip(x, phi, n)]
        h = runs[0].header(runs[0].snapshots[0]).h
        for label, (lm, lphi) in observed_gsmf(zt, h).items():
            ax.plot(lm, lphi, "o", ms=3, mfc="none", label=label)
            data.setdefault(f"z={zt:g}", {})[label] = {"log_mstar": lm.tolist(), "log_phi": lphi.tolist()}
        ax.set_title(f"z ~ {zt:g}", fontsize=9)
        ax.set_xlabel(r"log$_{10}$ M$_*$ [M$_\odot$]")
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel(r"log$_{10}$ $\Phi$ [Mpc$^{-3}$ dex$^{-1}$]")
    fig.suptitle("galaxy stellar mass functions (H19 Fig. 9); dotted: 32 gas particle masses",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "gsmf.png", dpi=100)
    plt.close(fig)
    return data, ["run", "z_target", "z", "log_mstar", "phi_mpc3_dex", "count"], rows, ["gsmf.png"]


def fig_accretion(runs, out, t_cut=None):
    """Fig. 7 (top): rates of the whole box by mode vs z; Figs. 7-8 (bottom): fraction of
    each mode vs host halo mass over the intervals ending nearest z = 0, 1, 2."""
    from pesph.analysis.accretion import MODES, T_CUT_H19, classify_accretion

    plt = _plt()
    fig, (ax, axm) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = dict(zip(MODES, ("tab:blue", "tab:red", "tab:green", "tab:grey")))
    data, rows, methods = {}, [], set()
    for k, run in enumerate(runs):
        # a generator: two consecutive outputs in memory at a time (Run keeps a few)
        seq = ((s, g, h) for s, h, g in (run.catalogues(p, whole=True) for p in run.snapshots))
        res = classify_accretion(seq, t_cut or T_CUT_H19)
        methods.add(res[0]["method"])
        z = np.array([r["z_mid"] for r in res])
        modes = [m for m in MODES if m != "wind" or res[-1]["has_wind_field"]]
        for m in modes:
            ax.plot(1 + z, [r["rate"][m] for r in res], STYLES[k % 4], color=colours[m],
                    label=m if k == 0 else None)
        ax.plot(1 + z, [sum(r["rate"].values()) for r in res], STYLES[k % 4], color="k",
                label="total" if k == 0 else None)
        if res[0]["method"] == "on-the-fly":
            # the rates at every on-the-fly find, thin, behind the interval means
            a_f = np.concatenate([r["finds"]["a"] for r in res])
            for m in modes:
                rate = np.concatenate([r["finds"]["rate"][m] for r in res])
                ax.plot(1 / a_f, rate, STYLES[k % 4], color=colours[m], lw=0.4, alpha=0.5)
        by_mass = {}
        for zt in (0.0, 1.0, 2.0):
            j = int(np.argmin([abs(r["z_end"] - zt) for r in res]))
            key = f"z_end={res[j]['z_end']:.2f}"
            if key in by_mass:
                continue
            by_mass[key] = _fractions_by_halo_mass(res[j])
            for m in modes:
                axm.plot(by_mass[key]["log_mhalo"], by_mass[key].get(m, []), STYLES[k % 4],
                         marker="o", ms=3, color=colours[m], alpha=1.3 - 0.3 * len(by_mass),
                         label=f"{m}, z = {res[j]['z_end']:.2f} ({run.label})")
        data[run.label] = {"method": res[0]["method"],
                           "intervals": [{key: v for key, v in r.items()
                                          if key not in ("per_galaxy", "host_mvir")} for r in res],
                           "by_halo_mass": by_mass}
        rows += [(run.label, r["z_start"], r["z_end"], r["dt_gyr"], *(r["rate"][m] for m in MODES))
                 for r in res]
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1e-3)
    axm.set_xlabel(r"log$_{10}$ M$_{vir}$ of the host [M$_\odot$]")
    axm.set_ylabel("fraction of the accreted mass")
    axm.legend(fontsize=6)
    _finish(plt, fig, ax, out / "accretion.png", "1 + z",
            r"accretion rate [M$_\odot$/yr] (whole box)",
            f"accretion by mode (H19 Figs. 7-8; {' and '.join(sorted(methods))} method); "
            + _styles(runs), 8)
    return data, ["run", "z_start", "z_end", "dt_gyr", *(f"rate_{m}_msun_yr" for m in MODES)], rows, \
        ["accretion.png"]


#: log10 M_vir [Msun] edges of the halo-mass split of the SFR density (Fig. C1)
SFRD_MASS_EDGES = (-np.inf, 11.0, 12.0, 13.0, np.inf)


def _fractions_by_halo_mass(interval) -> dict:
    """Fraction of the mass accreted in each mode by galaxies in hosts of each M_vir bin."""
    from pesph.analysis.accretion import MODES

    if interval["host_mvir"] is None or not len(interval["per_galaxy"]):
        return {"log_mhalo": [], "total_msun": [], "z": interval["z_end"]}
    hosted = interval["host_mvir"] > 0
    lm = np.log10(interval["host_mvir"][hosted])
    per = interval["per_galaxy"][hosted]
    bins = _mass_bins(lm)
    idx = np.digitize(lm, bins) - 1
    tot = np.array([per[idx == b].sum() for b in range(len(bins) - 1)])
    out = {"log_mhalo": (0.5 * (bins[1:] + bins[:-1])).tolist(), "total_msun": tot.tolist(),
           "z": interval["z_end"]}
    for j, m in enumerate(MODES):
        frac = np.array([per[idx == b, j].sum() for b in range(len(bins) - 1)])
        out[m] = np.divide(frac, tot, out=np.full(len(tot), np.nan), where=tot > 0).tolist()
    return out


def fig_sfrd(runs, out):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    data, rows = {}, []
    labels = [f"log M_vir < {SFRD_MASS_EDGES[1]:g}"] + \
        [f"{a:g}-{b:g}" for a, b in zip(SFRD_MASS_EDGES[1:-2], SFRD_MASS_EDGES[2:-1])] + \
        [f"> {SFRD_MASS_EDGES[-2]:g}"]
    for k, run in enumerate(runs):
        zs, rho, split = [], [], []
        for s in run.snapshots:
            snap = run.header(s)
            sfr = run.gas_sfr(s)
            if sfr is None:
                raise InputError(f"{s}: PartType0 has no StarFormationRate (a run without "
                                 "StarFormation has no SFR density)")
            vol = (snap.box / 1e3) ** 3
            zs.append(snap.z)
            rho.append(sfr / vol)
            h = run.haloes(s)
            lm = np.log10(np.maximum(h.m_vir, 1e-30))
            split.append([float(h.sfr[(lm >= a) & (lm < b)].sum() / vol)
                          for a, b in zip(SFRD_MASS_EDGES[:-1], SFRD_MASS_EDGES[1:])])
        split = np.array(split).reshape(len(zs), len(labels))
        data[run.label] = {"z": zs, "sfrd_msun_yr_mpc3": rho,
                           "by_halo_mass": {lab: split[:, j].tolist() for j, lab in enumerate(labels)}}
        rows += [(run.label, z, r, *sp) for z, r, sp in zip(zs, rho, split)]
        ax.plot(1 + np.array(zs), rho, STYLES[k % 4], marker="o", ms=3, color="k",
                label=f"{run.label}: all")
        for j, lab in enumerate(labels):
            ax.plot(1 + np.array(zs), np.where(split[:, j] > 0, split[:, j], np.nan), STYLES[k % 4],
                    marker="s", ms=3, color=f"C{j}", label=lab if k == 0 else None)
    md = np.genfromtxt(DATA / "madau_dickinson2014_sfrd.txt", usecols=(0, 1, 2, 3))
    # MD14 values are for a Salpeter IMF; x 0.63 for the Chabrier IMF of H19 (MD14 §3.1)
    ax.errorbar(1 + md[:, 0], 0.63 * 10 ** md[:, 1], fmt="o", ms=3, mfc="none", color="grey",
                label="Madau & Dickinson 2014 (x 0.63, Chabrier)")
    zz = np.linspace(0, 8, 100)
    ax.plot(1 + zz, 0.63 * 0.015 * (1 + zz) ** 2.7 / (1 + ((1 + zz) / 2.9) ** 5.6), "k--", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    _finish(plt, fig, ax, out / "sfrd.png", "1 + z",
            r"SFRD [M$_\odot$ yr$^{-1}$ Mpc$^{-3}$]", "cosmic SFR density (H19 Fig. C1)", 9)
    cols = [f"sfrd_logM_{a:g}_{b:g}".replace("inf", "") for a, b in
            zip(SFRD_MASS_EDGES[:-1], SFRD_MASS_EDGES[1:])]
    return data, ["run", "z", "sfrd_msun_yr_mpc3", *cols], rows, ["sfrd.png"]


def _nearest_output(run, z_target):
    """The snapshot of ``run`` nearest in redshift to ``z_target``."""
    zs = np.array([run.header(s).z for s in run.snapshots])
    return run.snapshots[int(np.argmin(np.abs(zs - z_target)))]


def fig_scaling(runs, out, targets=(0.0, 1.0, 2.0, 4.0)):
    plt = _plt()
    # one row per target redshift that some run resolves into a distinct output
    rows_z = []
    for zt in targets:
        picks = tuple(_nearest_output(r, zt) for r in runs)
        if picks not in [p for _, p in rows_z]:
            rows_z.append((zt, picks))
    fig, axes = plt.subplots(len(rows_z), 3, figsize=(13, 3.6 * len(rows_z)), squeeze=False)
    data, rows = {}, []
    for row, (zt, picks) in enumerate(rows_z):
        for k, (run, path) in enumerate(zip(runs, picks)):
            snap, haloes, gals = run.catalogues(path)
            c = gals.columns
            ok = c["MStars"] > 0
            lm = np.log10(c["MStars"][ok])
            # H19 App. E: galaxies without gas (no SF) get sSFR = 1e-3 / Gyr (Fig. E1); gas
            # fractions leave out the non-star-forming galaxies (Fig. E3)
            ssfr = np.where(c["SFR"][ok] > 0, c["sSFR"][ok], 1e-3)
            mgas = c["MGas"][ok]
            fgas = np.where(c["SFR"][ok] > 0, mgas / (mgas + c["MStars"][ok]), np.nan)
            with np.errstate(divide="ignore", invalid="ignore"):
                logz = np.log10(c["OxygenZ"][ok])
            bins = _mass_bins(lm)
            entry = {"z": snap.z, "log_mstar": lm.tolist(), "half_resolution_log_mstar":
                     float(np.log10(32 * gals.attrs["m_gas_initial_msun"])),
                     "oxygen_in_snapshot": bool(gals.attrs["oxygen"])}
            for ax, key, y in ((axes[row][0], "log_ssfr", np.log10(ssfr)), (axes[row][1], "f_gas", fgas),
                               (axes[row][2], "log_Z_O", logz)):
                r = _running(lm, y, bins)
                entry[key] = {"values": [None if not np.isfinite(v) else float(v) for v in y],
                              "binned": r}
                line, = ax.plot(r["x"], r["median"], STYLES[k % 4], label=f"{run.label} (z = {snap.z:.2f})")
                ax.fill_between(r["x"], r["p2.5"], r["p97.5"], color=line.get_color(), alpha=0.2)
                ax.scatter(lm, y, s=4, color=line.get_color(), alpha=0.5)
                ax.axvline(entry["half_resolution_log_mstar"], ls=":", color="k", lw=0.8)
                rows += [(run.label, zt, snap.z, key, x, m, lo, hi, n) for x, m, lo, hi, n in
                         zip(r["x"], r["median"], r["p2.5"], r["p97.5"], r["count"])]
            data.setdefault(f"z={zt:g}", {})[run.label] = entry
        for ax, yl in zip(axes[row], (r"log$_{10}$ sSFR [Gyr$^{-1}$]", r"M$_{gas}$ / (M$_{gas}$ + M$_*$)",
                                      r"log$_{10}$ Z$_O$ / Z$_{O,\odot}$ (SFR-weighted)")):
            ax.set_xlabel(r"log$_{10}$ M$_*$ [M$_\odot$]")
            ax.set_ylabel(yl)
        axes[row][0].legend(fontsize=7)
    fig.suptitle("galaxy scaling relations (H19 Figs. E1-E4): medians, 95 % envelopes; dotted: "
                 "32 gas particle masses", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=100)
    plt.close(fig)
    return data, ["run", "z_target", "z", "quantity", "log_mstar", "median", "p2.5", "p97.5",
                  "count"], rows, ["scaling.png"]


def make_figure(name: str, run_paths, output=None, overwrite: bool = False,
                max_memory_mb: float | None = None, **options) -> dict:
    """Draw figure ``name`` for the runs; returns {"files": [...], "data": ...}.

    ``max_memory_mb`` bounds the streamed reads (:mod:`pesph.analysis.stream`); ``options`` go
    to the figure (``projection``: centre, width, depth, zoom, resolution, axis, threads)."""
    if name == "all":
        return make_all_figures(run_paths, output, overwrite, max_memory_mb, **options)
    if name not in FIGURES:
        raise InputError(f"unknown figure {name!r}; known: {', '.join(FIGURES)}, all")
    out = Path(output or f"figures_{name}")
    _check_targets(name, out, overwrite)
    return _draw(name, _scratch_in(find_runs(run_paths, max_memory_mb), out), out, **options)


def _scratch_in(runs, out: Path):
    """Tile files of the halo and galaxy finders in the output directory."""
    for r in runs:
        r.scratch_dir = str(out)
    return runs


def _check_targets(name: str, out: Path, overwrite: bool) -> None:
    if not overwrite:
        for t in (out / f"{name}.{ext}" for ext in NUMBERS.get(name, ("json", "csv"))):
            if t.exists():
                raise InputError(f"{t}: exists (use --overwrite)")


def make_all_figures(run_paths, output=None, overwrite: bool = False,
                     max_memory_mb: float | None = None, **options) -> dict:
    """Every figure of :data:`FIGURES` for the runs, each in ``OUTPUT/NAME/`` (default
    ``figures/``): the whole analysis of a set of runs by one command. The runs are read once
    and their haloes and galaxies found once per output for all the figures. A figure the runs
    cannot make (e.g. ``sfrd`` of a run without star formation) is skipped with its reason,
    which the returned ``skipped`` and ``figures.json`` record."""
    out = Path(output or "figures")
    for name in FIGURES:
        _check_targets(name, out / name, overwrite)
    runs = _scratch_in(find_runs(run_paths, max_memory_mb), out)
    files, skipped = [], {}
    for name in FIGURES:
        print(f"pesph: figures all: {name} ...", flush=True)
        try:
            files += _draw(name, runs, out / name, **(options if name == "projection" else {}))["files"]
        except InputError as exc:
            skipped[name] = str(exc)
            print(f"pesph: figures all: {name} skipped: {exc}", flush=True)
    from pesph.io.atomic import atomic_path

    with atomic_path(out / "figures.json", overwrite=True) as tmp:
        tmp.write_text(json.dumps({"runs": {r.label: r.snapshots for r in runs}, "files": files,
                                   "skipped": skipped}, indent=1))
    return {"files": files + [str(out / "figures.json")], "skipped": skipped}


def _draw(name: str, runs, out: Path, **options) -> dict:
    targets = [out / f"{name}.{ext}" for ext in NUMBERS.get(name, ("json", "csv"))]
    out.mkdir(parents=True, exist_ok=True)
    data, header, rows, pngs = globals()[f"fig_{name}"](runs, out, **options)
    from pesph.io.atomic import atomic_path

    with atomic_path(targets[0], overwrite=True) as tmp:
        tmp.write_text(json.dumps({"figure": name, "runs": {r.label: r.snapshots for r in runs},
                                   "data": data}, indent=1, default=_jsonable))
    with atomic_path(targets[1], overwrite=True) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
    return {"files": [str(out / p) for p in pngs] + [str(t) for t in targets], "data": data}


def fig_projection(runs, out, centre="halo", width=None, depth=None, zoom=None,
                   resolution: int = 512, axis: str = "z", threads: int = 0):
    """H19 Fig. 4: the projected gas density of each run's last output, one panel per run, the
    same region in every panel (the centre found in the first run), log10 of the slab's mean
    density over the cosmic baryon mean on one colour scale; the images in projection.hdf5."""
    from pesph.analysis.projection import project_snapshot
    from pesph.io.atomic import atomic_path
    import h5py

    from pesph.analysis.projection import most_massive_halo_centre

    plt = _plt()
    images, data, rows = [], {}, []
    memory = runs[0].max_memory_mb
    if isinstance(centre, str) and centre == "halo":
        # the same region in every panel: the runs start from the same initial conditions
        centre = most_massive_halo_centre(runs[0].snapshots[-1], max_memory_mb=memory)
        zoom = 4.0 if zoom is None else zoom
    for run in runs:
        path = run.snapshots[-1]
        res = project_snapshot(path, centre, width, depth, resolution, axis, zoom, memory,
                               threads)
        images.append(res)
        od = res.overdensity
        pos = od[od > 0]
        entry = {"snapshot": path, "z": res.redshift, "centre_kpc": res.centre.tolist(),
                 "width_kpc": res.width, "depth_kpc": res.depth, "axis": res.axis,
                 "resolution": od.shape[0], "kernel": res.kernel,
                 "mass_in_image_msun": res.mass_in_image, "n_particles": res.n_particles,
                 "mean_column_msun_kpc2": res.mean_column,
                 "overdensity_min": float(pos.min()) if pos.size else 0.0,
                 "overdensity_max": float(od.max()), "empty_pixels": int(od.size - pos.size)}
        data[run.label] = entry
        rows.append((run.label, path, res.redshift, *res.centre, res.width, res.depth, res.axis,
                     od.shape[0], res.mass_in_image, entry["overdensity_min"],
                     entry["overdensity_max"], entry["empty_pixels"]))
    logs = [np.log10(np.where(r.overdensity > 0, r.overdensity, np.nan)) for r in images]
    hi = max(float(np.nanmax(x)) for x in logs)
    lo = max(min(float(np.nanmin(x)) for x in logs), hi - 10.0)   # H19: 1 - 1e10
    fig, axes = plt.subplots(1, len(runs), figsize=(4.6 * len(runs) + 1.2, 4.4), squeeze=False,
                             layout="constrained")
    for ax, run, res, lg in zip(axes[0], runs, images, logs):
        ext = [res.extent[0] / 1e3, res.extent[1] / 1e3, res.extent[2] / 1e3, res.extent[3] / 1e3]
        im = ax.imshow(lg.T, origin="lower", extent=ext, cmap="inferno", vmin=lo, vmax=hi,
                       interpolation="nearest")
        names = {"z": ("x", "y"), "x": ("y", "z"), "y": ("z", "x")}[res.axis]
        ax.set_xlabel(f"{names[0]} - centre [comoving Mpc]")
        ax.set_ylabel(f"{names[1]} - centre [comoving Mpc]")
        ax.set_title(f"{run.label}, z = {res.redshift:.2f}, depth {res.depth / 1e3:.3g} Mpc",
                     fontsize=9)
    fig.colorbar(im, ax=list(axes[0]), label=r"log$_{10}$ $\rho$ / <$\rho_b$> (slab mean)")
    fig.suptitle("projected gas density (H19 Fig. 4)", fontsize=9)
    fig.savefig(out / "projection.png", dpi=110)
    plt.close(fig)
    with atomic_path(out / "projection.hdf5", overwrite=True) as tmp:
        with h5py.File(tmp, "w") as f:
            for run, res in zip(runs, images):
                g = f.create_group(run.label.replace("/", "_"))
                d = g.create_dataset("SurfaceDensity", data=res.surface_density)
                d.attrs["units"] = "Msun / comoving kpc^2 (no h)"
                g.create_dataset("Overdensity", data=res.overdensity).attrs["units"] = \
                    "Sigma / (depth x mean comoving baryon density)"
                for key, v in data[run.label].items():
                    g.attrs[key] = v
                g.attrs["index_order"] = "[i, j]: pixel i along the first image axis, j along the second"
    header = ["run", "snapshot", "z", "centre_x_kpc", "centre_y_kpc", "centre_z_kpc", "width_kpc",
              "depth_kpc", "axis", "resolution", "mass_in_image_msun", "overdensity_min",
              "overdensity_max", "empty_pixels"]
    return data, header, rows, ["projection.png"]


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return str(v)
