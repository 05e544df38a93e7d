"""Initial conditions: lattices, glasses and the standard problems' set-ups.

``make_ics(name, resolution, seed)`` returns the IC dict of a standard problem (see
:mod:`pesph.ics.generators`); :mod:`pesph.ics.lattice` and :mod:`pesph.ics.glass` provide the
particle arrangements and :mod:`pesph.ics.units` the internal units.
"""

from pesph._lazy import lazy_exports

# Imported on first use: the CLI loads this package for its subcommands, and the glass maker's
# scipy.spatial would otherwise sit in the resident set of every run.
__getattr__ = lazy_exports(__name__, {
    **{k: "generators" for k in ("GENERATORS", "make_blob", "make_gresho", "make_ics",
                                 "make_kelvin_helmholtz", "make_sedov", "make_sod")},
    "make_glass": "glass", "relax_glass": "glass",
    "cubic_lattice": "lattice", "fcc_lattice": "lattice"})

__all__ = ["GENERATORS", "cubic_lattice", "fcc_lattice", "make_blob", "make_glass",
           "make_gresho", "make_ics", "make_kelvin_helmholtz", "make_sedov", "make_sod",
           "relax_glass"]
