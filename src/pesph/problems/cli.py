"""``pesph problem``, ``pesph compare`` and ``pesph convergence`` (standard problems, issue 3).

::

    pesph problem NAME [--scheme PRESET | --params FILE] [--resolution F] [--output DIR]
                       [--threads N] [--overwrite] [--time-end T] [--lattice KIND]
    pesph compare NAME --schemes desph,pesph,pesph-cd10-ac [--resolution F] [--output DIR] ...
    pesph convergence gresho [--resolutions F1 F2 ...] [--scheme PRESET] [--output DIR] ...

The logic lives in :mod:`pesph.problems.runner`.
"""

from __future__ import annotations

import argparse

from pesph.errors import PesphError
from pesph.problems import ALIASES, PROBLEM_NAMES


def _problem_name(text: str) -> str:
    key = ALIASES.get(text, text)
    if key not in PROBLEM_NAMES:
        raise argparse.ArgumentTypeError(
            f"unknown problem {text!r}; known: {', '.join(PROBLEM_NAMES)} (kh)")
    return key


def _ic_kwargs(args) -> dict:
    return {"lattice": args.lattice} if getattr(args, "lattice", None) else {}


def _check_lattice(name: str, args) -> None:
    if getattr(args, "lattice", None) and name in ("kelvin_helmholtz", "blob"):
        raise PesphError(f"{name}: --lattice is not supported (the seed prescribes lattices)")


def _cmd_problem(args) -> int:
    from pesph.problems.runner import format_metrics, run_problem

    if args.scheme and args.params:
        raise PesphError("problem: give --scheme or --params, not both")
    _check_lattice(args.name, args)
    output = args.output or f"{args.name}_{args.scheme or 'default'}"
    m = run_problem(args.name, scheme=args.scheme, resolution=args.resolution, output=output,
                    params=args.params, threads=args.threads, overwrite=args.overwrite,
                    seed=args.seed, time_end=args.time_end, ic_kwargs=_ic_kwargs(args))
    print(format_metrics(m))
    print(f"pesph: metrics in {output}/metrics.json; figures: {', '.join(m.get('figures', []))}")
    return 0


def _cmd_compare(args) -> int:
    from pesph.problems.runner import compare

    _check_lattice(args.name, args)
    schemes = [s.strip() for s in args.schemes.split(",") if s.strip()]
    if not schemes:
        raise PesphError("compare: --schemes is empty")
    output = args.output or f"{args.name}_compare"
    res = compare(args.name, schemes, resolution=args.resolution, output=output,
                  threads=args.threads, overwrite=args.overwrite, seed=args.seed,
                  time_end=args.time_end, ic_kwargs=_ic_kwargs(args))
    print(res["table"])
    print(f"pesph: figures {', '.join(res['figures'])} and compare_metrics.md/json in {output}")
    return 0


def _cmd_convergence(args) -> int:
    from pesph.problems.runner import convergence

    if args.name != "gresho":
        raise PesphError(f"convergence: only gresho is supported, not {args.name}")
    output = args.output or "gresho_convergence"
    res = convergence("gresho", args.resolutions, scheme=args.scheme, output=output,
                      threads=args.threads, overwrite=args.overwrite, seed=args.seed,
                      time_end=args.time_end, ic_kwargs=_ic_kwargs(args))
    for key, run in res["runs"].items():
        print(f"resolution {key}: n_side {run['n_side']}, L1(v_phi) = {run['l1_vphi']:.4g} "
              f"({run['wall_seconds']:.0f} s)")
    if "slope" in res:
        print(f"slope p (L1 ~ n_side^-p) = {res['slope']['value']:.3f}")
    print(f"pesph: {output}/convergence.json, {output}/convergence.png")
    return 0


def _common(p: argparse.ArgumentParser, resolution_default: float | None = 1.0) -> None:
    if resolution_default is not None:
        p.add_argument("-r", "--resolution", type=float, default=resolution_default,
                       help="particle-number factor (1 = the published set-up; default "
                            f"{resolution_default:g})")
    p.add_argument("-o", "--output", default=None, help="output directory")
    p.add_argument("-t", "--threads", type=int, default=None, help="OpenMP threads")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results of an earlier run in the output directory")
    p.add_argument("--seed", type=int, default=0, help="IC seed (glass set-ups; default 0)")
    p.add_argument("--time-end", type=float, default=None,
                   help="stop earlier than the problem's end time (code units)")
    p.add_argument("--lattice", choices=("cubic", "fcc", "glass"), default=None,
                   help="particle arrangement for sedov, sod, gresho (default: the generator's)")


def register(subparsers) -> None:
    """Add the ``problem``, ``compare`` and ``convergence`` subcommands."""
    names = ", ".join(PROBLEM_NAMES)
    p = subparsers.add_parser("problem", help="run a standard hydrodynamics problem with "
                                              "diagnostics and figures")
    p.add_argument("name", type=_problem_name, help=f"problem: {names} (or kh)")
    p.add_argument("--scheme", default=None,
                   help="numerical scheme preset (desph, pesph, pesph-cd10-ac); default: the "
                        "problem's params.yml")
    p.add_argument("--params", default=None, help="parameter file instead of the problem's")
    _common(p)
    p.set_defaults(func=_cmd_problem)

    c = subparsers.add_parser("compare", help="run a problem with several schemes on identical "
                                              "ICs; side-by-side figure and metric table")
    c.add_argument("name", type=_problem_name, help=f"problem: {names} (or kh)")
    c.add_argument("--schemes", default="desph,pesph,pesph-cd10-ac",
                   help="comma-separated presets (default desph,pesph,pesph-cd10-ac)")
    _common(c)
    c.set_defaults(func=_cmd_compare)

    v = subparsers.add_parser("convergence", help="Gresho vortex L1(v_phi) vs resolution")
    v.add_argument("name", type=_problem_name, help="gresho")
    v.add_argument("--resolutions", type=float, nargs="+", default=[1 / 64, 1 / 8, 1.0],
                   help="particle-number factors (default 1/64 1/8 1: n_side 32, 64, 128)")
    v.add_argument("--scheme", default=None, help="preset (default: gresho params.yml)")
    _common(v, resolution_default=None)
    v.set_defaults(func=_cmd_convergence)


__all__ = ["register"]
