"""pesph: cosmological SPH with density-entropy and pressure-entropy formulations.

Implements the numerical system of Huang et al. 2019 (MNRAS 484, 2021). The public names below are
imported lazily, so that the pure-Python parts (exact solutions, cooling tables, cosmology helpers)
work without loading the compiled engine:

- ``Engine``, ``EngineParams``: the C++ engine (``pesph._engine``; contract in docs/engine-api.md)
- ``load_config``, ``Simulation``: YAML parameters and the run loop (``pesph.config``, ``pesph.driver``)
- ``read_ic``, ``write_snapshot``: HDF5 I/O in the GADGET-4/SWIFT layout (``pesph.io``)
- ``CoolingModel``, ``CoolingConfig``: radiative cooling (``pesph.cooling``)
"""

from importlib import import_module

__version__ = "0.1.0"

_PUBLIC = {
    "Engine": "pesph._engine",
    "EngineParams": "pesph._engine",
    "load_config": "pesph.config",
    "Simulation": "pesph.driver",
    "read_ic": "pesph.io",
    "write_snapshot": "pesph.io",
    "CoolingModel": "pesph.cooling",
    "CoolingConfig": "pesph.cooling",
}

__all__ = sorted(_PUBLIC) + ["__version__"]


def __getattr__(name):
    if name in _PUBLIC:
        return getattr(import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'pesph' has no attribute {name!r}")
