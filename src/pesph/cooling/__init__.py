"""Radiative cooling and photoionisation heating (Katz, Weinberg & Hernquist 1996 network).

Usable on its own from Python::

    from pesph.cooling import CoolingConfig, CoolingModel
    model = CoolingModel(CoolingConfig(uvb="hm12", metals="photoionised"))
    u_new = model.update_energy(u_cgs, rho_phys_cgs, dt_s, z, Z)

See ``docs/cooling.md`` for the physics, units and table provenance.
"""

from .config import CoolingConfig
from .errors import CoolingConfigError, CoolingError, CoolingInputError, CoolingTableError
from .model import CoolingModel, CoolingRates, T_from_u, physical_density, u_from_T
from .uvb import UVBackground

__all__ = [
    "CoolingConfig", "CoolingModel", "CoolingRates", "UVBackground", "CoolingError",
    "CoolingConfigError", "CoolingTableError", "CoolingInputError", "u_from_T", "T_from_u",
    "physical_density",
]
