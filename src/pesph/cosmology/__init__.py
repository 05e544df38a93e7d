"""Cosmology: background, linear power spectrum, initial conditions and particle-mesh gravity.

Public API (see docs/cosmology.md):
``Cosmology``, ``TimeIntegrationFactors`` (background); ``LinearPower`` (power);
``make_cosmological_ics`` (ics); ``write_ics``, ``read_particles`` (ics_io); ``PMSolver`` (pm).
"""

from .background import Cosmology, TimeIntegrationFactors
from .ics import make_cosmological_ics
from .ics_io import read_particles, write_ics
from .pm import PMSolver
from .power import LinearPower

__all__ = ["Cosmology", "LinearPower", "PMSolver", "TimeIntegrationFactors", "make_cosmological_ics",
           "read_particles", "write_ics"]
