"""Command-line front ends for cosmological ICs and analysis.

``pesph ic cosmo --box BOX_MPC_H --n N --z-start Z [--gas] [--seed S] [--zeldovich] [--output F]``
``pesph analyse fof|power|massfunction SNAPSHOT [--output PREFIX] ...``

``register(subparsers)`` adds both to the main ``pesph`` parser; ``python -m pesph.cosmology.cli``
runs them standalone. Each command returns an exit code (0 success, 2 user error).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np


def _cmd_ic(args) -> int:
    from .background import Cosmology
    from .ics import make_cosmological_ics
    from .ics_io import write_ics

    if args.n < 2 or args.n % 2:
        print(f"pesph: error: ic cosmo: --n must be an even integer >= 2, got {args.n}", file=sys.stderr)
        return 2
    cosmo = Cosmology(Omega_m=args.omega_m, Omega_L=args.omega_l, Omega_b=args.omega_b, h=args.h,
                      n_s=args.n_s, sigma_8=args.sigma_8)
    out = args.output or f"ics_{args.box:g}Mpch_{args.n}_z{args.z_start:g}.hdf5"
    if os.path.exists(out) and not args.overwrite:
        print(f"pesph: error: ic cosmo: {out} exists (use --overwrite)", file=sys.stderr)
        return 2
    parts, header = make_cosmological_ics(args.box, args.n, args.z_start, cosmo, gas=args.gas,
                                          seed=args.seed, zeldovich=args.zeldovich,
                                          power_model=args.power_model, workers=args.workers)
    try:
        write_ics(out, parts, header, overwrite=args.overwrite)
    except OSError as exc:  # permission, a file where a directory should be, a full disk
        print(f"pesph: error: ic cosmo: {out}: cannot write the initial conditions: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return 2
    n_tot = sum(len(p["Coordinates"]) for p in parts.values())
    print(f"wrote {out}: {n_tot} particles, box {args.box:g} Mpc/h, z = {args.z_start:g}, "
          f"{header['pesph_ic_generator']}, P(k) {header['pesph_power_model']}")
    return 0


#: particle types of ``pesph analyse fof|power|massfunction``
MATTER_TYPES = ("PartType0", "PartType1")
#: bytes per particle of the whole-snapshot FoF (positions, masses, velocities, tree, pairs)
FOF_IN_MEMORY_BYTES = 300


def _header(path) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f["Header"].attrs.items()}


def _matter_chunks(path, rows: int, fields=("Coordinates", "Masses", "Velocities")):
    """(type, first row, {dataset: chunk}) of the matter types in row chunks (code units; a
    missing Masses dataset from Header/MassTable)."""
    import h5py

    with h5py.File(path, "r") as f:
        header = f["Header"].attrs
        for t in MATTER_TYPES:
            if t not in f or "Coordinates" not in f[t]:
                continue
            grp = f[t]
            n = len(grp["Coordinates"])
            for a in range(0, n, max(int(rows), 1)):
                b = min(a + int(rows), n)
                out = {}
                for name in fields:
                    if name == "Masses" and name not in grp:
                        mt = np.asarray(header.get("MassTable", np.zeros(6)))
                        out[name] = np.full(b - a, mt[int(t[-1])])
                    else:
                        out[name] = grp[name][a:b]
                yield t, a, out


def _matter_count(path) -> int:
    import h5py

    with h5py.File(path, "r") as f:
        return sum(len(f[t]["Coordinates"]) for t in MATTER_TYPES
                   if t in f and "Coordinates" in f[t])


def _load_matter(path):
    """Gas and dark matter of a snapshot: positions (kpc/h), masses (1e10 Msun/h), velocities,
    header."""
    parts = {}
    for t, _, d in _matter_chunks(path, 1 << 62):
        parts[t] = d
    if not parts:
        raise ValueError(f"{path}: no PartType0/PartType1 groups")
    header = _header(path)
    pos = np.concatenate([p["Coordinates"] for p in parts.values()])
    mass = np.concatenate([p["Masses"] for p in parts.values()])
    vel = np.concatenate([p["Velocities"] for p in parts.values()])
    return pos, mass, vel, header


def _fof_tiled(path, box, b, min_members, max_memory_mb, scratch_dir):
    """FoF of the gas and dark matter of ``path`` on spatial tiles within ``max_memory_mb``
    (:mod:`pesph.analysis.tiles`): the same groups as the whole-snapshot FoF."""
    from pesph.analysis import tiles as T
    from pesph.analysis.stream import chunk_rows

    n = _matter_count(path)
    link = b * (box**3 / n) ** (1.0 / 3.0)
    rows = chunk_rows(200, max_memory_mb)
    hist = np.zeros((T.HIST_CELLS,) * 3, dtype=np.int64)
    for _, _, d in _matter_chunks(path, rows, ("Coordinates",)):
        T.histogram(T.wrap(np.asarray(d["Coordinates"], float), box), box, out=hist)
    grid = T.choose_tiles(hist, box, link, T.FOF_TILE_BYTES, max_memory_mb, f"the FoF of {path}")
    dtype = T.record_dtype([("mass", np.float64), ("vel", np.float64, 3)])

    def records():
        offset, last = 0, None
        for t, a, d in _matter_chunks(path, rows):
            if t != last and last is not None:
                offset += done
            last, done = t, a + len(d["Coordinates"])
            rec = np.zeros(len(d["Coordinates"]), dtype=dtype)
            rec["row"] = offset + a + np.arange(len(rec))
            rec["pos"], rec["mass"], rec["vel"] = d["Coordinates"], d["Masses"], d["Velocities"]
            yield rec

    with T.scratch(scratch_dir) as tmp:
        spill = T.Spill(tmp, dtype)
        T.bin_records(grid, spill, records(), T.Progress(f"particles of {path} to {grid.count} "
                                                         "tiles", n), max_memory_mb)
        return T.tiled_fof(grid, spill, link, min_members, velocities=True,
                           what=f"FoF of {path}").catalogue


def _power_streamed(path, box, n_mesh, rows, **kw):
    """:func:`pesph.analysis.power_spectrum.power_spectrum` with the CIC assignment in row
    chunks (the mesh, not the particles, in memory)."""
    from pesph.analysis.power_spectrum import power_spectrum_of_density
    from pesph.cosmology.pm import cic_assign

    rho, sm, sm2 = None, 0.0, 0.0
    for _, _, d in _matter_chunks(path, rows, ("Coordinates", "Masses")):
        m = np.asarray(d["Masses"], float)
        part = cic_assign(np.asarray(d["Coordinates"], float) / 1e3, m, n_mesh, box / 1e3)
        rho = part if rho is None else rho + part
        sm, sm2 = sm + np.sum(m), sm2 + np.sum(m**2)
    if rho is None:
        raise ValueError(f"{path}: no PartType0/PartType1 groups")
    return power_spectrum_of_density(rho, sm, sm2, box / 1e3, **kw)


def _readable_log_ticks(axis, lo: float, hi: float) -> None:
    """Tick labels on a log axis that neither overlap nor vanish: decades only when the range
    spans several, 1-2-5 steps within one or two decades, no minor-tick labels."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    decades = np.log10(hi / lo) if lo > 0 and hi > lo else 0.0
    subs = (1.0,) if decades > 3 else (1.0, 2.0, 5.0) if decades > 0.7 else \
        (1.0, 1.5, 2.0, 3.0, 5.0, 7.0)
    axis.set_major_locator(LogLocator(base=10, subs=subs))
    axis.set_major_formatter(FuncFormatter(_tick_text))
    axis.set_minor_formatter(NullFormatter())


def _tick_text(v, _pos=None) -> str:
    if v <= 0:
        return ""
    e = int(np.floor(np.log10(v) + 1e-9))
    m = v / 10.0**e
    if -2 <= e <= 3:
        return f"{v:g}"
    return (f"{m:g}" + r"$\times$" if abs(m - 1) > 1e-6 else "") + f"$10^{{{e}}}$"


def _plot(path, x, ys, xlabel, ylabel, title, logx=True, logy=True):
    """One log-log figure: measured points (with error bars where given) and model lines, so
    that coinciding models stay visible (different dash patterns, drawn above the points)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    styles = iter([("-", 2.2), ("--", 1.6), (":", 2.0), ("-.", 1.6)])
    for label, (y, err, measured) in ys.items():
        if measured:
            ax.errorbar(x, y, yerr=err, fmt="o-", ms=4, lw=1, capsize=2, label=label,
                        color="k", zorder=2)
        else:
            ls, lw = next(styles)
            ax.plot(x, y, ls=ls, lw=lw, label=label, zorder=3)
    ax.set_xscale("log" if logx else "linear")
    values = np.concatenate([np.asarray(y, float).ravel() for y, _, _ in ys.values()]) \
        if ys else np.array([])
    positive = values[np.isfinite(values) & (values > 0)]
    ax.set_yscale("log" if logy and len(positive) else "linear")
    xs = np.asarray(x, float)
    xs = xs[np.isfinite(xs) & (xs > 0)]
    if logx and len(xs):
        _readable_log_ticks(ax.xaxis, xs.min(), xs.max())
    if ax.get_yscale() == "log":
        _readable_log_ticks(ax.yaxis, positive.min(), positive.max())
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="major")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _is_cosmological(header) -> bool:
    return float(header.get("Omega0", 0.0) or 0.0) > 0.0


def _cmd_analyse(args) -> int:
    from pesph.analysis.fof import friends_of_friends

    if args.what in ("haloes", "galaxies"):
        from pesph.analysis.cli import analyse_catalogue

        return analyse_catalogue(args)

    from pesph.analysis.stream import chunk_rows
    from pesph.analysis.tiles import memory_bytes

    try:
        header = _header(args.snapshot)
        n_matter = _matter_count(args.snapshot)
        if not n_matter:
            raise ValueError(f"{args.snapshot}: no PartType0/PartType1 groups")
    except (OSError, KeyError, ValueError) as exc:
        print(f"pesph: error: analyse: {exc}", file=sys.stderr)
        return 2
    if not _is_cosmological(header):
        print(f"pesph: error: analyse {args.what}: {args.snapshot} is not a cosmological "
              "snapshot (Header/Omega0 is 0); fof, power and massfunction need a periodic "
              "cosmological box", file=sys.stderr)
        return 2
    boxes = np.atleast_1d(np.asarray(header["BoxSize"], float))
    if not np.allclose(boxes, boxes[0]):
        print(f"pesph: error: analyse {args.what}: {args.snapshot} has a non-cubic box "
              f"{boxes.tolist()}", file=sys.stderr)
        return 2
    box = float(boxes[0])
    z = float(np.asarray(header.get("Redshift", 0.0)).reshape(-1)[0])
    name = os.path.basename(args.snapshot)
    prefix = args.output or os.path.splitext(args.snapshot)[0] + f"_{args.what}"
    result = {"snapshot": args.snapshot, "redshift": z, "box_size_kpc_h": box}
    where = f"{name}, z = {z:.3g}, box {box / 1e3:g} Mpc/h"
    if args.what == "power":
        from pesph.analysis.power_spectrum import power_spectrum
        from .power import LinearPower

        # the CIC assignment in chunks: the particles' positions and masses and the CIC
        # temporaries (~120 B per particle) plus the meshes within --max-memory
        mesh_bytes = 3 * 8 * args.n_mesh**3
        rows = chunk_rows(120, max(memory_bytes(args.max_memory) - mesh_bytes, 2**20) / 2**20)
        res = _power_streamed(args.snapshot, box, args.n_mesh, rows, n_bins=args.n_bins,
                              subtract_shot_noise=not args.no_shot_noise, workers=args.workers,
                              log_bins=not args.linear_bins)
        ok = res["n_modes"] > 0
        k, pk = res["k"][ok], res["power"][ok]
        lin = LinearPower(model=args.power_model)(k, z)
        result.update(k_h_mpc=k.tolist(), power_mpc3_h3=pk.tolist(),
                      n_modes=res["n_modes"][ok].tolist(), shot_noise=res["shot_noise"],
                      linear_theory=lin.tolist())
        _plot(prefix + ".png", k, {"measured": (pk, None, True), f"linear theory z = {z:.3g}":
                                   (lin, None, False)},
              "k [h/Mpc]", "P(k) [(Mpc/h)$^3$]", f"matter power spectrum: {where}")
        k_nyq = np.pi * args.n_mesh / (box / 1e3)
        low = k < 0.25 * k_nyq
        amp = (f"; P / P_linear = {float(np.mean(pk[low] / lin[low])):.3g} (mean over "
               f"{int(low.sum())} bins below k_Nyquist/4 = {0.25 * k_nyq:.3g} h/Mpc)"
               if np.any(low) else "")
        print(f"power spectrum of {name} (z = {z:.4g}): {len(k)} bins, k = {k[0]:.3g} - "
              f"{k[-1]:.3g} h/Mpc, P(k_min) = {pk[0]:.4g} (Mpc/h)^3 (linear theory "
              f"{lin[0]:.4g}){amp}")
    else:
        if n_matter * FOF_IN_MEMORY_BYTES <= memory_bytes(args.max_memory):
            pos, mass, vel, _ = _load_matter(args.snapshot)
            cat = friends_of_friends(pos, box, b=args.b, mass=mass, vel=vel,
                                     min_members=args.min_members)
            del pos, mass, vel
        else:
            from pesph.errors import InputError

            try:
                cat = _fof_tiled(args.snapshot, box, args.b, args.min_members, args.max_memory,
                                 os.path.dirname(os.path.abspath(prefix)))
            except InputError as exc:
                print(f"pesph: error: analyse {args.what}: {exc}", file=sys.stderr)
                return 2
        m_msun_h = cat.mass * 1e10
        if args.what == "fof":
            result.update(linking_length_kpc_h=cat.linking_length, n_groups=len(cat),
                          mass_msun_h=m_msun_h.tolist(), count=cat.count.tolist(),
                          centre_kpc_h=cat.centre_of_mass.tolist(), velocity=cat.velocity.tolist())
            # an empty catalogue (e.g. at high z) still gets its (empty) figure
            _plot(prefix + ".png", np.arange(1, len(cat) + 1),
                  {f"{len(cat)} FoF groups (b = {args.b:g}, >= {args.min_members} members)":
                   (m_msun_h, None, True)}, "rank", r"M [$M_\odot/h$]", f"FoF group masses: {where}")
            head = (f"FoF on {name} (z = {z:.4g}, b = {args.b:g}, linking length "
                    f"{cat.linking_length:.4g} kpc/h): {len(cat)} groups with >= "
                    f"{args.min_members} members")
            if len(cat):
                head += (f"; largest {m_msun_h.max():.4g} Msun/h ({int(cat.count.max())} "
                         f"particles), smallest {m_msun_h.min():.4g} Msun/h")
            print(head)
        else:
            from pesph.analysis.mass_function import compare_with_models, measured_mass_function

            if len(cat) == 0:
                print(f"pesph: error: analyse massfunction: no FoF groups with >= "
                      f"{args.min_members} members in {name} (z = {z:.4g}); try a later "
                      "snapshot or a smaller --min-members", file=sys.stderr)
                return 2
            mf = measured_mass_function(m_msun_h, box / 1e3, n_bins=args.n_bins)
            models = compare_with_models(mf, z)
            ok = mf["count"] > 0
            result.update({k: np.asarray(v).tolist() for k, v in mf.items()})
            result["models"] = {k: v.tolist() for k, v in models.items()}
            curves = {f"FoF ({len(cat)} groups)": (mf["dn_dlog10m"][ok], mf["error"][ok], True)}
            curves.update({_model_label(k): (v[ok], None, False) for k, v in models.items()})
            _plot(prefix + ".png", 10 ** mf["log10_m"][ok], curves, r"M [$M_\odot/h$]",
                  r"dn/dlog$_{10}$M [(Mpc/h)$^{-3}$]", f"halo mass function: {where}")
            lm = mf["log10_m"][ok]
            line = (f"mass function of {name} (z = {z:.4g}): {len(cat)} FoF groups, "
                    f"M = {10 ** lm[0]:.3g} - {10 ** lm[-1]:.3g} Msun/h in {int(ok.sum())} bins")
            for key, v in models.items():
                good = ok & (np.asarray(v) > 0)
                if np.any(good):
                    ratio = np.exp(np.mean(np.log(mf["dn_dlog10m"][good] / np.asarray(v)[good])))
                    line += f"; measured / {_model_label(key)} = {ratio:.3g} (geometric mean)"
            print(line)
    with open(prefix + ".json", "w") as fh:
        json.dump(result, fh, indent=1)
    print(f"wrote {prefix}.json and {prefix}.png")
    return 0


def _model_label(key: str) -> str:
    return {"sheth_tormen": "Sheth & Tormen 1999 (pesph)",
            "sheth99": "Sheth & Tormen 1999 (colossus)",
            "tinker08": "Tinker et al. 2008 (colossus)"}.get(key, key.replace("_", " "))


def register(subparsers) -> None:
    """Add the ``ic`` and ``analyse`` subcommands to an argparse subparsers object."""
    from pesph.cli import name_type, positive_number

    power_models = ["auto", "camb", "eh98", "eh98-nowiggle"]
    power_type = name_type(power_models, what="power model")
    ic = subparsers.add_parser("ic", help="generate initial conditions")
    ic_sub = ic.add_subparsers(dest="ic_kind", required=True, metavar="KIND")
    from pesph.ics.cli import register_disc

    register_disc(ic_sub)
    c = ic_sub.add_parser("cosmo", help="periodic LambdaCDM box (2LPT or Zel'dovich)")
    c.add_argument("--box", type=positive_number, required=True,
                   help="box side in comoving Mpc/h")
    c.add_argument("--n", type=int, required=True, help="particles per dimension and species (even)")
    c.add_argument("--z-start", type=float, default=100.0,
                   help="starting redshift (default 100)")
    c.add_argument("--gas", action="store_true", help="add gas particles (Omega_b split)")
    c.add_argument("--seed", type=int, default=12345,
                   help="random seed of the white-noise field (default 12345; the same seed, "
                        "--box and --n reproduce the ICs exactly)")
    c.add_argument("--zeldovich", action="store_true", help="first order only")
    c.add_argument("--output", default=None,
                   help="output HDF5 file (default ics_<box>Mpch_<n>_z<z>.hdf5)")
    c.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    c.add_argument("--power-model", default="auto", type=power_type,
                   help="linear P(k): auto (camb if installed, else eh98), camb, eh98 "
                        "(Eisenstein & Hu 1998 with BAO) or eh98-nowiggle (default auto)")
    from .background import Cosmology

    d = Cosmology()  # defaults from the Cosmology section (pesph.config.sections)
    c.add_argument("--omega-m", type=float, default=d.Omega_m, help=f"Omega_matter (default {d.Omega_m})")
    c.add_argument("--omega-l", type=float, default=d.Omega_L, help=f"Omega_Lambda (default {d.Omega_L})")
    c.add_argument("--omega-b", type=float, default=d.Omega_b, help=f"Omega_baryon (default {d.Omega_b})")
    c.add_argument("--h", type=float, default=d.h,
                   help=f"Hubble parameter H0 / (100 km/s/Mpc) (default {d.h})")
    c.add_argument("--n-s", type=float, default=d.n_s,
                   help=f"spectral index of the primordial power (default {d.n_s})")
    c.add_argument("--sigma-8", type=float, default=d.sigma_8,
                   help=f"rms linear overdensity in 8 Mpc/h spheres at z = 0 (default {d.sigma_8})")
    c.add_argument("--workers", type=int, default=1, help="FFT threads (default 1)")
    c.set_defaults(func=_cmd_ic)

    an = subparsers.add_parser("analyse", help="analyse a cosmological snapshot: FoF groups, "
                                               "power spectrum or halo mass function")
    an.add_argument("what", type=name_type(["fof", "power", "massfunction", "haloes", "galaxies"],
                                           {"mass-function": "massfunction", "halos": "haloes"},
                                           what="analysis"),
                    help="fof (friends-of-friends groups), power (matter power spectrum), "
                         "massfunction (FoF halo mass function vs Sheth-Tormen), haloes "
                         "(spherical-overdensity haloes with baryons by phase) or galaxies "
                         "(SKID-style galaxies and their haloes; HDF5 catalogues)")
    an.add_argument("snapshot", help="pesph snapshot or IC file (GADGET/SWIFT HDF5 layout)")
    an.add_argument("--output", default=None,
                    help="output prefix (PREFIX.json, PREFIX.png; default SNAPSHOT_<what>)")
    an.add_argument("--b", type=positive_number, default=0.2,
                    help="fof, massfunction: FoF linking length in units of the mean "
                         "inter-particle spacing (default 0.2)")
    an.add_argument("--min-members", type=int, default=32,
                    help="fof, massfunction: smallest group kept, in particles (default 32)")
    an.add_argument("--n-mesh", type=int, default=64,
                    help="power: FFT mesh cells per side for the density assignment "
                         "(default 64)")
    an.add_argument("--n-bins", type=int, default=12,
                    help="power, massfunction: number of k or mass bins (default 12)")
    an.add_argument("--no-shot-noise", action="store_true",
                    help="power: do not subtract the shot noise")
    an.add_argument("--linear-bins", action="store_true",
                    help="power: linear k bins (default: logarithmic; a wide first linear bin biases "
                         "the comparison with linear theory at low k)")
    an.add_argument("--workers", type=int, default=1,
                    help="power: FFT threads (default 1)")
    an.add_argument("--power-model", default="auto", type=power_type,
                    help="power: linear P(k) drawn for comparison (auto, camb, eh98, "
                         "eh98-nowiggle; default auto)")
    from pesph.analysis.cli import add_catalogue_options

    add_catalogue_options(an)
    an.set_defaults(func=_cmd_analyse)


def main(argv=None) -> int:
    """Standalone entry point (``python -m pesph.cosmology.cli``)."""
    parser = argparse.ArgumentParser(prog="pesph")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
