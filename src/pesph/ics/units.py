"""Internal units of the problem generators and temperature <-> internal-energy conversion.

Internal units (docs/engine-api.md default ``Units`` section): length 1 kpc, mass 1e10 Msun,
velocity 1 km/s. Derived: time kpc/(km/s) = 3.0857e16 s = 0.9778 Gyr; energy
1e10 Msun (km/s)^2 = 1.988e53 erg; specific internal energy (km/s)^2. Gravity is not used by any
standard problem, so G never enters.

Temperatures are converted with u = k_B T / ((gamma - 1) mu m_p), an ideal monatomic gas of mean
molecular weight mu (in proton masses). Constants: CODATA 2018 k_B and m_p, IAU 2015 nominal solar
mass, IAU 2012 au-based parsec, Julian year.
"""

from __future__ import annotations

K_BOLTZMANN_CGS = 1.380649e-16  # erg / K
PROTON_MASS_CGS = 1.67262192369e-24  # g
MSUN_CGS = 1.98841e33  # g
KPC_CGS = 3.0856775814913673e21  # cm
KMS_CGS = 1.0e5  # cm / s
YEAR_S = 3.15576e7  # Julian year in s

LENGTH_UNIT_CGS = KPC_CGS
MASS_UNIT_CGS = 1.0e10 * MSUN_CGS
VELOCITY_UNIT_CGS = KMS_CGS
TIME_UNIT_S = LENGTH_UNIT_CGS / VELOCITY_UNIT_CGS
ENERGY_UNIT_CGS = MASS_UNIT_CGS * VELOCITY_UNIT_CGS**2
DENSITY_UNIT_CGS = MASS_UNIT_CGS / LENGTH_UNIT_CGS**3

#: 1 erg in code energy units (1e10 Msun (km/s)^2).
ERG_IN_CODE = 1.0 / ENERGY_UNIT_CGS
#: 1 Myr and 1 Gyr in code time units (kpc / (km/s)).
MYR_IN_CODE = 1.0e6 * YEAR_S / TIME_UNIT_S
GYR_IN_CODE = 1.0e3 * MYR_IN_CODE
#: 1 Msun / kpc^3 in code density units.
MSUN_PER_KPC3_IN_CODE = 1.0e-10

UNITS = {
    "length": "kpc",
    "mass": "1e10 Msun",
    "velocity": "km/s",
    "time": "kpc/(km/s) = 0.9778 Gyr",
    "u": "(km/s)^2",
    "UnitLength_in_cm": LENGTH_UNIT_CGS,
    "UnitMass_in_g": MASS_UNIT_CGS,
    "UnitVelocity_in_cm_per_s": VELOCITY_UNIT_CGS,
}


def temperature_to_u(temperature, mu: float, gamma: float = 5.0 / 3.0):
    """Specific internal energy (km/s)^2 of an ideal gas at temperature T [K].

    u = k_B T / ((gamma - 1) mu m_p), converted from cm^2/s^2 to (km/s)^2.

    Parameters
    ----------
    temperature : float or ndarray
        Temperature in K.
    mu : float
        Mean molecular weight in proton masses (1 for the seed's Sedov set-up, 0.6 for ionised
        primordial gas).
    gamma : float
        Adiabatic index.
    """
    return K_BOLTZMANN_CGS * temperature / ((gamma - 1.0) * mu * PROTON_MASS_CGS) / KMS_CGS**2


def u_to_temperature(u, mu: float, gamma: float = 5.0 / 3.0):
    """Temperature [K] of specific internal energy u [(km/s)^2]; inverse of temperature_to_u."""
    return u * KMS_CGS**2 * (gamma - 1.0) * mu * PROTON_MASS_CGS / K_BOLTZMANN_CGS


def sound_speed(u, gamma: float = 5.0 / 3.0):
    """Adiabatic sound speed c = sqrt(gamma (gamma - 1) u), in the velocity unit of sqrt(u)."""
    return (gamma * (gamma - 1.0) * u) ** 0.5
