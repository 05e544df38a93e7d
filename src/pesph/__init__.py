"""pesph: cosmological SPH with density-entropy and pressure-entropy formulations.

Implements the numerical system of Huang et al. 2019 (MNRAS 484, 2021). The C++ engine lives in
``pesph._engine``; it is imported lazily so that the pure-Python parts (exact solutions, cooling
tables, cosmology helpers) work even before the extension is built.
"""

__version__ = "0.1.0"
