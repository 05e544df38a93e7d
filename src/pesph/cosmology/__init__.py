"""Cosmology: background, linear power spectrum, initial conditions and particle-mesh gravity.

Public API (see docs/cosmology.md):
``Cosmology``, ``TimeIntegrationFactors`` (background); ``LinearPower`` (power);
``make_cosmological_ics`` (ics); ``PMSolver`` (pm).
"""

from .background import Cosmology, TimeIntegrationFactors

__all__ = ["Cosmology", "TimeIntegrationFactors"]
