"""Halo mass functions: measured from a FoF catalogue, and models for comparison.

Units: masses in Msun/h, volumes in (Mpc/h)^3 (comoving), so dn/dlog10 M is in (Mpc/h)^-3.
Models: our own Sheth & Tormen (1999, MNRAS 308, 119, eq. 10 with A = 0.3222, a = 0.707,
p = 0.3) on the pesph linear power spectrum, and, when colossus is importable, any
``colossus.lss.mass_function`` model (Diemer 2018, ApJS 239, 35), e.g. "sheth99" (FoF) or
"tinker08" (Tinker et al. 2008, spherical overdensity; "200m" is the usual counterpart of
FoF b = 0.2).
"""

from __future__ import annotations

import math

import numpy as np

from pesph.cosmology.background import RHO_CRIT_H_SCALED, Cosmology
from pesph.cosmology.power import LinearPower

#: Linear collapse threshold of the spherical top hat in EdS, 3/20 (12 pi)^(2/3).
DELTA_C = 0.15 * (12.0 * math.pi) ** (2.0 / 3.0)
#: Mean matter density per Omega_m in Msun/h per (Mpc/h)^3.
RHO_CRIT_MSUN_MPC = RHO_CRIT_H_SCALED * 1e10 * 1e9


def measured_mass_function(masses, box_size_mpc_h: float, n_bins: int = 10, m_min=None, m_max=None):
    """dn/dlog10 M of a halo catalogue with Poisson errors.

    Parameters
    ----------
    masses : array
        Halo masses in Msun/h.
    box_size_mpc_h : float
        Comoving box side in Mpc/h.

    Returns
    -------
    dict with ``log10_m`` (bin centres), ``edges``, ``count``, ``dn_dlog10m`` and ``error``
    (sqrt(count) / (V dlog10 M); zero-count bins get the 1-sigma upper value 1.84 of Gehrels 1986).
    """
    masses = np.asarray(masses, dtype=float)
    lo = np.log10(m_min if m_min is not None else masses.min())
    hi = np.log10(m_max if m_max is not None else masses.max() * 1.0001)
    edges = np.linspace(lo, hi, n_bins + 1)
    count, _ = np.histogram(np.log10(masses), bins=edges)
    V = box_size_mpc_h**3
    dlog = np.diff(edges)
    err = np.where(count > 0, np.sqrt(count), 1.84) / (V * dlog)
    return {"log10_m": 0.5 * (edges[1:] + edges[:-1]), "edges": edges, "count": count,
            "dn_dlog10m": count / (V * dlog), "error": err}


def sheth_tormen_multiplicity(sigma, delta_c: float = DELTA_C):
    """Sheth & Tormen (1999) multiplicity f(sigma) = A sqrt(2 a nu^2/pi) [1 + (a nu^2)^-p] e^(-a nu^2/2).

    nu = delta_c / sigma; A = 0.3222 normalises int f dln(1/sigma) to 1 (all mass in halos).
    """
    A, a, p = 0.3222, 0.707, 0.3
    nu2 = a * (delta_c / np.asarray(sigma, dtype=float)) ** 2
    return A * np.sqrt(2.0 * nu2 / math.pi) * (1.0 + nu2**-p) * np.exp(-0.5 * nu2)


def sheth_tormen(M, z: float = 0.0, cosmo: Cosmology | None = None, power: LinearPower | None = None,
                 delta_c: float = DELTA_C):
    """Sheth & Tormen (1999) dn/dlog10 M in (Mpc/h)^-3 for M in Msun/h (comoving).

    dn/dlnM = (rho_m / M) f(sigma) |d ln sigma / d ln M|, with
    f = A sqrt(2 a nu^2 / pi) [1 + (a nu^2)^-p] exp(-a nu^2 / 2), nu = delta_c / sigma(M, z)
    (ST99 eq. 10 in the f(sigma) form of Jenkins et al. 2001), sigma from the top-hat filtered
    linear spectrum (``LinearPower.sigma_mass``).
    """
    cosmo = cosmo or Cosmology()
    power = power or LinearPower(cosmo)
    M = np.atleast_1d(np.asarray(M, dtype=float))
    eps = 1e-3
    s = power.sigma_mass(np.concatenate([M, M * (1 - eps), M * (1 + eps)]), z)
    sig, s_lo, s_hi = np.split(np.atleast_1d(s), 3)
    dlns_dlnm = (np.log(s_hi) - np.log(s_lo)) / (math.log(1 + eps) - math.log(1 - eps))
    f = sheth_tormen_multiplicity(sig, delta_c)
    rho_m = cosmo.Omega_m * RHO_CRIT_MSUN_MPC
    return math.log(10.0) * rho_m / M * f * np.abs(dlns_dlnm)


def colossus_mass_function(M, z: float = 0.0, cosmo: Cosmology | None = None, model: str = "sheth99",
                           mdef: str | None = None):
    """dn/dlog10 M in (Mpc/h)^-3 from ``colossus.lss.mass_function.massFunction`` (M in Msun/h).

    ``mdef`` defaults to "fof" for sheth99/press74 and "200m" otherwise (Tinker 2008 is calibrated
    on spherical-overdensity masses). Colossus uses its own Eisenstein & Hu (1998) spectrum
    normalised to the same sigma_8 and no radiation (relspecies=False) to match ``Cosmology``.
    """
    from colossus.cosmology import cosmology as ccosmo
    from colossus.lss import mass_function as cmf

    cosmo = cosmo or Cosmology()
    ccosmo.setCosmology("pesph", {"flat": abs(cosmo.Omega_k) < 1e-12, "H0": 100.0 * cosmo.h,
                                  "Om0": cosmo.Omega_m, "Ode0": cosmo.Omega_L, "Ob0": cosmo.Omega_b,
                                  "sigma8": cosmo.sigma_8, "ns": cosmo.n_s, "Tcmb0": cosmo.T_cmb,
                                  "relspecies": False})
    if mdef is None:
        mdef = "fof" if model in ("sheth99", "press74", "jenkins01", "watson13") else "200m"
    dndlnm = cmf.massFunction(np.asarray(M, dtype=float), z, mdef=mdef, model=model, q_out="dndlnM")
    return math.log(10.0) * np.asarray(dndlnm)


def compare_with_models(measured: dict, z: float, cosmo: Cosmology | None = None,
                        models=("sheth99", "tinker08"), power_model: str = "eh98"):
    """Model values at the measured bin centres: {"sheth_tormen": ..., "<colossus model>": ...}.

    ``power_model`` is the pesph spectrum behind our Sheth-Tormen curve (EH98 by default, the
    same shape colossus uses). Colossus models are skipped when colossus is not importable.
    """
    M = 10.0 ** measured["log10_m"]
    out = {"sheth_tormen": sheth_tormen(M, z, cosmo, LinearPower(cosmo or Cosmology(), power_model))}
    try:
        import colossus  # noqa: F401
    except ImportError:
        return out
    for m in models:
        out[m] = colossus_mass_function(M, z, cosmo, m)
    return out
