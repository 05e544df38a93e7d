"""Cosmology: background, linear power spectrum, initial conditions and particle-mesh gravity.

Public API (see docs/cosmology.md):
``Cosmology``, ``TimeIntegrationFactors`` (background); ``LinearPower`` (power);
``make_cosmological_ics`` (ics); ``write_ics``, ``read_particles`` (ics_io); ``PMSolver`` (pm).
"""

from pesph._lazy import lazy_exports

# Imported on first use: every run loads this package (its PM module registers itself), and
# SciPy's integrate and fft hold ~50 MB resident that a run without a PM does not need.
__getattr__ = lazy_exports(__name__, {
    "Cosmology": "background", "TimeIntegrationFactors": "background",
    "make_cosmological_ics": "ics", "read_particles": "ics_io", "write_ics": "ics_io",
    "PMSolver": "pm", "LinearPower": "power"})


__all__ = ["Cosmology", "LinearPower", "PMSolver", "TimeIntegrationFactors", "make_cosmological_ics",
           "read_particles", "write_ics"]
