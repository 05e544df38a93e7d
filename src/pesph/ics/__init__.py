"""Initial conditions: lattices, glasses and the standard problems' set-ups.

``make_ics(name, resolution, seed)`` returns the IC dict of a standard problem (see
:mod:`pesph.ics.generators`); :mod:`pesph.ics.lattice` and :mod:`pesph.ics.glass` provide the
particle arrangements and :mod:`pesph.ics.units` the internal units.
"""

from pesph.ics.generators import (GENERATORS, make_blob, make_gresho, make_ics,
                                  make_kelvin_helmholtz, make_sedov, make_sod)
from pesph.ics.glass import make_glass, relax_glass
from pesph.ics.lattice import cubic_lattice, fcc_lattice

__all__ = ["GENERATORS", "cubic_lattice", "fcc_lattice", "make_blob", "make_glass",
           "make_gresho", "make_ics", "make_kelvin_helmholtz", "make_sedov", "make_sod",
           "relax_glass"]
