"""Command-line front ends of the galaxy and halo analysis.

``pesph analyse haloes|galaxies SNAPSHOT [--output FILE] [--overwrite] [--tau L] [--centre C]``
writes an HDF5 catalogue (:mod:`pesph.analysis.catalogue`); the ``analyse`` subcommand itself
lives in :mod:`pesph.cosmology.cli`, which hands these two over to :func:`analyse_catalogue`.

``pesph figures NAME RUN [RUN...] [--output DIR] [--overwrite] [--max-memory MB]`` draws one of
the figures of :mod:`pesph.analysis.figures` for the runs (directories of snapshots, or snapshot
files) and writes its numbers as NAME.json and NAME.csv (the projection's images also as
projection.hdf5); ``projection`` takes ``--centre``, ``--width``, ``--depth``, ``--zoom``,
``--resolution``, ``--axis``, ``--threads``.
"""

from __future__ import annotations

import os
import sys
import time

from pesph.errors import InputError


def add_catalogue_options(parser) -> None:
    """Options of ``pesph analyse haloes|galaxies`` (added to the shared ``analyse`` parser)."""
    parser.add_argument("--overwrite", action="store_true",
                        help="haloes, galaxies: replace an existing catalogue")
    parser.add_argument("--tau", type=float, default=None,
                        help="galaxies: SKID linking length and softening in comoving kpc "
                             "(default 0.04 of the mean dark-matter spacing)")
    parser.add_argument("--max-memory", type=float, default=None, metavar="MB",
                        help="bound of the analysis' memory [MiB] beyond the interpreter: "
                             "read buffers (default 256); haloes, galaxies and fof on spatial "
                             "tiles when the snapshot does not fit it (default: half of the "
                             "available memory); power's mesh assignment in chunks")
    parser.add_argument("--centre", choices=("auto", "potential", "densest"), default="auto",
                        help="haloes, galaxies: halo centre, the potential minimum (needs the "
                             "Potential dataset) or the densest dark-matter particle "
                             "(default auto: potential when present)")


def analyse_catalogue(args) -> int:
    """``pesph analyse haloes|galaxies``: find them, print a summary, write the catalogue."""
    from pesph.analysis.catalogue import write_catalogue
    from pesph.analysis.galaxies import IN_MEMORY_BYTES, find_galaxies, find_galaxies_file
    from pesph.analysis.haloes import find_haloes, find_haloes_file
    from pesph.analysis.snapshot_data import load_snapshot, read_header
    from pesph.analysis.tiles import memory_bytes

    t0 = time.perf_counter()
    out = args.output or os.path.splitext(args.snapshot)[0] + f"_{args.what}.hdf5"
    if not out.endswith((".hdf5", ".h5")):
        out += ".hdf5"
    if os.path.exists(out) and not args.overwrite:
        raise InputError(f"{out}: exists (use --overwrite)")
    hd = read_header(args.snapshot)
    fits = sum(hd.counts.values()) * IN_MEMORY_BYTES <= memory_bytes(args.max_memory)
    scratch = os.path.dirname(os.path.abspath(out))
    try:
        if fits:
            snap = load_snapshot(args.snapshot, max_memory_mb=args.max_memory)
            _progress(f"read {args.snapshot}: {len(snap.gas)} gas, {len(snap.dm)} dark matter, "
                      f"{len(snap.stars)} star particles, z = {snap.z:.3f}", t0)
            haloes = find_haloes(snap, b=args.b, min_members=args.min_members, centre=args.centre)
        else:
            snap = hd
            _progress(f"{args.snapshot}: {hd.counts['gas']} gas, {hd.counts['dm']} dark matter, "
                      f"{hd.counts['stars']} star particles, z = {hd.z:.3f}: more than "
                      f"--max-memory holds, on spatial tiles", t0)
            haloes = find_haloes_file(args.snapshot, b=args.b, min_members=args.min_members,
                                      centre=args.centre, max_memory_mb=args.max_memory,
                                      scratch_dir=scratch)
        _progress(f"{len(haloes)} SO haloes (Delta_c = {haloes.attrs['Delta_c']:.1f}, centre "
                  f"{haloes.attrs['centre']})", t0)
        galaxies = None
        if args.what == "galaxies":
            galaxies = (find_galaxies(snap, tau=args.tau, haloes=haloes) if fits else
                        find_galaxies_file(args.snapshot, tau=args.tau, haloes=haloes,
                                           max_memory_mb=args.max_memory, scratch_dir=scratch))
            _progress(f"{len(galaxies)} galaxies ({int(galaxies.columns['Resolved'].sum())} "
                      "resolved)", t0)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    write_catalogue(out, snap, haloes=haloes, galaxies=galaxies, overwrite=args.overwrite)
    line = f"{args.what} of {os.path.basename(args.snapshot)} (z = {snap.z:.3f}): "
    if galaxies is not None:
        c = galaxies.columns
        line += (f"{len(galaxies)} galaxies, {int(c['Satellite'].sum())} satellites"
                 + (f", largest M* = {c['MStars'][0]:.3g} Msun" if len(galaxies) else "") + "; ")
    line += f"{len(haloes)} haloes" + (f", largest M_vir = {haloes.m_vir[0]:.3g} Msun"
                                       if len(haloes) else "")
    print(line)
    print(f"wrote {out} ({time.perf_counter() - t0:.1f} s)")
    return 0


def _progress(text: str, t0: float) -> None:
    print(f"pesph: [{time.perf_counter() - t0:6.1f} s] {text}", file=sys.stderr)


def _cmd_figures(args) -> int:
    from pesph.analysis.figures import make_figure

    options = {}
    if args.name in ("projection", "all"):
        options = {"centre": _centre(args.centre), "width": args.width, "depth": args.depth,
                   "zoom": args.zoom, "resolution": args.resolution, "axis": args.axis,
                   "threads": args.threads}
    else:
        given = [o for o in ("width", "depth", "zoom") if getattr(args, o) is not None]
        if given or args.centre != "halo":
            raise InputError(f"--{(given or ['centre'])[0]} is an option of the projection "
                             f"figure, not of {args.name}")
    res = make_figure(args.name, args.runs, output=args.output, overwrite=args.overwrite,
                      max_memory_mb=args.max_memory, **options)
    print(f"pesph: figure {args.name}: wrote {', '.join(res['files'])}")
    return 0


def _centre(text: str):
    """--centre halo | box | X,Y,Z [comoving kpc]."""
    if text in ("halo", "box"):
        return text
    try:
        values = [float(w) for w in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise InputError(f"--centre must be halo, box or three numbers X,Y,Z (comoving kpc), "
                         f"got {text!r}")
    return values


def register(subparsers) -> None:
    """Add the ``figures`` subcommand."""
    from pesph.analysis.figures import FIGURES
    from pesph.cli import name_type

    f = subparsers.add_parser("figures", help="draw a figure of Huang et al. 2019 (§5-6) for "
                                              "any set of cosmological runs, with its numbers")
    f.add_argument("name", type=name_type(FIGURES + ("all",), {"hot-fraction": "hotfraction"},
                                          what="figure"),
                   help=f"figure: {', '.join(FIGURES)}, or all (each in OUTPUT/NAME/)")
    f.add_argument("runs", nargs="+", metavar="RUN",
                   help="run output directories (their snapshots) or snapshot files")
    f.add_argument("--output", default=None, help="output directory (default figures_NAME; figures/ for all)")
    f.add_argument("--overwrite", action="store_true", help="replace earlier NAME.json/csv")
    f.add_argument("--max-memory", type=float, default=None, metavar="MB",
                   help="bound of the analysis' memory [MiB]: streamed reads (default 256), "
                        "haloes and galaxies on spatial tiles when a snapshot does not fit it "
                        "(default: half of the available memory)")
    p = f.add_argument_group("projection (H19 Fig. 4)")
    p.add_argument("--centre", default="halo", metavar="C",
                   help="image centre: halo (the most massive FoF halo, default), box (the box "
                        "centre) or X,Y,Z in comoving kpc")
    p.add_argument("--width", type=float, default=None,
                   help="image width [comoving kpc] (default box / 2^zoom)")
    p.add_argument("--depth", type=float, default=None,
                   help="slab depth along the line of sight [comoving kpc] (default the width)")
    p.add_argument("--zoom", type=float, default=None,
                   help="magnification as in H19 Fig. 4: width = box / 2^zoom (default 4 around "
                        "a halo, 0 otherwise)")
    p.add_argument("--resolution", type=int, default=512, help="pixels per side (default 512)")
    p.add_argument("--axis", choices=("x", "y", "z"), default="z", help="line of sight")
    p.add_argument("--threads", type=int, default=0, help="OpenMP threads (default: all)")
    f.set_defaults(func=_cmd_figures)
