"""Physical constants in cgs units used by the cooling module.

Values are CODATA 2018 / IAU, rounded to the precision that matters for rate fits whose own
accuracy is at the per-cent level (Katz, Weinberg & Hernquist 1996, hereafter KWH96, Table 2).
All quantities are physical (not comoving).
"""

#: Boltzmann constant [erg K^-1]
K_B = 1.380649e-16
#: proton mass [g]; KWH96 express n_H = X rho / m_p
M_P = 1.67262192e-24
#: hydrogen atom mass [g] (used to convert element mass fractions to number ratios)
M_H = 1.6735575e-24
#: electron mass [g]
M_E = 9.1093837e-28
#: speed of light [cm s^-1]
C_LIGHT = 2.99792458e10
#: Thomson cross-section [cm^2]
SIGMA_T = 6.6524587e-25
#: radiation constant a = 4 sigma_SB / c [erg cm^-3 K^-4]
A_RAD = 7.5657233e-15
#: electron volt [erg]
EV = 1.602176634e-12
#: present-day CMB temperature [K] (Fixsen 2009)
T_CMB0 = 2.7255
#: seconds per year
YEAR = 3.15576e7
#: (km/s)^2 in erg/g: converts specific energies given in (km/s)^2 to cgs
KMS2_TO_CGS = 1.0e10

#: ionisation potentials [erg] (KWH96 Table 2 cooling by collisional ionisation uses them)
CHI_HI = 13.6 * EV
CHI_HEI = 24.6 * EV
CHI_HEII = 54.4 * EV

#: atomic masses in units of m_H for the elements of the Wiersma et al. (2009) tables
ATOMIC_MASS = {
    "Hydrogen": 1.00794, "Helium": 4.002602, "Carbon": 12.0107, "Nitrogen": 14.0067,
    "Oxygen": 15.9994, "Neon": 20.1797, "Magnesium": 24.305, "Silicon": 28.0855,
    "Sulphur": 32.065, "Calcium": 40.078, "Iron": 55.845,
}
