"""Gresho-Chan vortex: a stationary, rotating, pressure-supported equilibrium.

Gresho & Chan (1990), Int. J. Numer. Methods Fluids 11, 621; in the form used by Liska & Wendroff
(2003) and by SPH papers (e.g. Springel 2010; Hopkins 2015, section 4.1.4), with the parameters of
``validation.md``: uniform density rho = 1, gamma = 5/3, and (code units, r the cylindrical radius
from the vortex axis)

    v_phi = 5 r                        (r < 0.2)
            2 - 5 r                    (0.2 <= r < 0.4)
            0                          (r >= 0.4)
    P     = 5 + 12.5 r^2               (r < 0.2)
            9 + 12.5 r^2 - 20 r + 4 ln(5 r)   (0.2 <= r < 0.4)
            3 + 4 ln 2                 (r >= 0.4)

The pressure is the integral of the radial balance dP/dr = rho v_phi^2 / r with P continuous,
so the flow is an exact steady solution of the Euler equations for any gamma.
"""

from __future__ import annotations

import numpy as np

GRESHO_RHO = 1.0
GRESHO_GAMMA = 5.0 / 3.0


def gresho_vphi(r: np.ndarray) -> np.ndarray:
    """Azimuthal velocity v_phi(r) of the Gresho-Chan vortex (code units; validation.md).

    Parameters
    ----------
    r : array_like
        Cylindrical radius from the vortex axis (>= 0).

    Returns
    -------
    ndarray
        v_phi, positive = counter-clockwise about +z.
    """
    r = np.asarray(r, dtype=float)
    return np.where(r < 0.2, 5.0 * r, np.where(r < 0.4, 2.0 - 5.0 * r, 0.0))


def gresho_pressure(r: np.ndarray) -> np.ndarray:
    """Pressure P(r) of the Gresho-Chan vortex for rho = 1 (code units; validation.md).

    Obtained by integrating dP/dr = rho v_phi^2 / r outward from P(0) = 5 and keeping P
    continuous at r = 0.2 and r = 0.4.

    Parameters
    ----------
    r : array_like
        Cylindrical radius (>= 0).

    Returns
    -------
    ndarray
        Pressure.
    """
    r = np.asarray(r, dtype=float)
    # np.where evaluates every branch; guard log(5r) at r = 0 (that branch is unused there).
    safe = np.maximum(r, 1e-300)
    inner = 5.0 + 12.5 * r**2
    middle = 9.0 + 12.5 * r**2 - 20.0 * r + 4.0 * np.log(5.0 * safe)
    outer = np.full_like(r, 3.0 + 4.0 * np.log(2.0))
    return np.where(r < 0.2, inner, np.where(r < 0.4, middle, outer))


def gresho_equilibrium_residual(r: np.ndarray, rho: float = GRESHO_RHO,
                                dr: float = 1e-6) -> np.ndarray:
    """Residual of the radial momentum balance, dP/dr - rho v_phi^2 / r, by central differences.

    A check that :func:`gresho_pressure` and :func:`gresho_vphi` form an equilibrium; it is zero to
    the finite-difference truncation error O(dr^2) away from the kinks at r = 0.2 and 0.4.

    Parameters
    ----------
    r : array_like
        Radii (> dr).
    rho : float
        Density (the profiles above assume rho = 1).
    dr : float
        Finite-difference step.

    Returns
    -------
    ndarray
        dP/dr - rho v_phi^2 / r at each r.
    """
    r = np.asarray(r, dtype=float)
    dpdr = (gresho_pressure(r + dr) - gresho_pressure(r - dr)) / (2.0 * dr)
    return dpdr - rho * gresho_vphi(r) ** 2 / r
