"""Linear matter power spectrum: CAMB when importable, else Eisenstein & Hu (1998).

Units: k in comoving h/Mpc, P(k) in (Mpc/h)^3, at z = 0 unless a redshift is given (then scaled by
the linear growth factor squared, D1(z)^2, from ``background.Cosmology.growth_factor``).
Normalisation: sigma_8 by top-hat integration,
sigma^2(R) = 1/(2 pi^2) int k^2 P(k) W^2(kR) dk, W(x) = 3 (sin x - x cos x)/x^3 (Peebles 1980).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import integrate

from .background import Cosmology


def tophat_window(x):
    """Fourier transform of a real-space top hat, W(x) = 3 (sin x - x cos x) / x^3 (series for small x)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1e-3
    xs = np.where(small, 1.0, x)
    w = 3.0 * (np.sin(xs) - xs * np.cos(xs)) / xs**3
    return np.where(small, 1.0 - x**2 / 10.0 + x**4 / 280.0, w)


def eisenstein_hu_transfer(k_hmpc, cosmo: Cosmology, wiggles: bool = True):
    """Eisenstein & Hu (1998, ApJ 496, 605) matter transfer function T(k) (dimensionless).

    ``wiggles=True``: the full fit with baryon acoustic oscillations, eqs. (16)-(24) with the
    parameters of eqs. (2)-(7), (10)-(15) and (23)-(24). ``wiggles=False``: the zero-wiggle
    ("no-wiggle") form of section 4.2, eqs. (26)-(31). k is in comoving h/Mpc; the fitting formulae
    use k in 1/Mpc internally. Valid for Omega_b/Omega_m < 0.5 and 0.025 < Omega_m h^2 < 0.25
    (quoted accuracy of a few per cent against CMBfast).
    """
    k = np.asarray(k_hmpc, dtype=float) * cosmo.h  # 1/Mpc
    om_h2 = cosmo.Omega_m * cosmo.h**2
    ob_h2 = cosmo.Omega_b * cosmo.h**2
    fb = cosmo.Omega_b / cosmo.Omega_m
    fc = cosmo.Omega_c / cosmo.Omega_m
    theta = cosmo.T_cmb / 2.7
    if not wiggles:
        # eqs. (26), (28)-(31)
        s = 44.5 * math.log(9.83 / om_h2) / math.sqrt(1.0 + 10.0 * ob_h2**0.75)
        alpha_g = 1.0 - 0.328 * math.log(431.0 * om_h2) * fb + 0.38 * math.log(22.3 * om_h2) * fb**2
        gamma_eff = cosmo.Omega_m * cosmo.h * (alpha_g + (1.0 - alpha_g) / (1.0 + (0.43 * k * s) ** 4))
        q = k / cosmo.h * theta**2 / gamma_eff
        L0 = np.log(2.0 * math.e + 1.8 * q)
        C0 = 14.2 + 731.0 / (1.0 + 62.5 * q)
        return L0 / (L0 + C0 * q**2)

    z_eq = 2.50e4 * om_h2 * theta**-4  # eq. (2)
    k_eq = 7.46e-2 * om_h2 * theta**-2  # eq. (3), 1/Mpc
    b1 = 0.313 * om_h2**-0.419 * (1.0 + 0.607 * om_h2**0.674)  # eq. (4)
    b2 = 0.238 * om_h2**0.223
    z_d = 1291.0 * om_h2**0.251 / (1.0 + 0.659 * om_h2**0.828) * (1.0 + b1 * ob_h2**b2)
    R = lambda z: 31.5 * ob_h2 * theta**-4 * (z / 1e3) ** -1  # noqa: E731  eq. (5)
    R_d, R_eq = R(z_d), R(z_eq)
    s = (2.0 / (3.0 * k_eq) * math.sqrt(6.0 / R_eq)
         * math.log((math.sqrt(1.0 + R_d) + math.sqrt(R_d + R_eq)) / (1.0 + math.sqrt(R_eq))))  # eq. (6)
    k_silk = 1.6 * ob_h2**0.52 * om_h2**0.73 * (1.0 + (10.4 * om_h2) ** -0.95)  # eq. (7)
    q = k / (13.41 * k_eq)  # eq. (10)

    a1 = (46.9 * om_h2) ** 0.670 * (1.0 + (32.1 * om_h2) ** -0.532)  # eq. (11)
    a2 = (12.0 * om_h2) ** 0.424 * (1.0 + (45.0 * om_h2) ** -0.582)
    alpha_c = a1**-fb * a2 ** (-(fb**3))
    bb1 = 0.944 / (1.0 + (458.0 * om_h2) ** -0.708)  # eq. (12)
    bb2 = (0.395 * om_h2) ** -0.0266
    beta_c = 1.0 / (1.0 + bb1 * (fc**bb2 - 1.0))

    def T0_tilde(alpha, beta):  # eqs. (19)-(20)
        C = 14.2 / alpha + 386.0 / (1.0 + 69.9 * q**1.08)
        L = np.log(math.e + 1.8 * beta * q)
        return L / (L + C * q**2)

    f = 1.0 / (1.0 + (k * s / 5.4) ** 4)  # eq. (18)
    T_c = f * T0_tilde(1.0, beta_c) + (1.0 - f) * T0_tilde(alpha_c, beta_c)  # eq. (17)

    y = (1.0 + z_eq) / (1.0 + z_d)
    sq = math.sqrt(1.0 + y)
    G = y * (-6.0 * sq + (2.0 + 3.0 * y) * math.log((sq + 1.0) / (sq - 1.0)))  # eq. (15)
    alpha_b = 2.07 * k_eq * s * (1.0 + R_d) ** -0.75 * G  # eq. (14)
    beta_node = 8.41 * om_h2**0.435  # eq. (23)
    beta_b = 0.5 + fb + (3.0 - 2.0 * fb) * math.sqrt((17.2 * om_h2) ** 2 + 1.0)  # eq. (24)
    ks = np.maximum(k * s, 1e-30)
    s_tilde = s / (1.0 + (beta_node / ks) ** 3) ** (1.0 / 3.0)  # eq. (22)
    x = k * s_tilde
    j0 = np.where(np.abs(x) < 1e-8, 1.0, np.sin(x) / np.where(x == 0, 1.0, x))
    T_b = (T0_tilde(1.0, 1.0) / (1.0 + (ks / 5.2) ** 2)
           + alpha_b / (1.0 + (beta_b / ks) ** 3) * np.exp(-((k / k_silk) ** 1.4))) * j0  # eq. (21)
    return fb * T_b + fc * T_c  # eq. (16)


def camb_available() -> bool:
    """True if the CAMB Python package can be imported."""
    try:
        import camb  # noqa: F401
    except Exception:  # pragma: no cover - depends on the environment
        return False
    return True


@functools.lru_cache(maxsize=8)
def _camb_table(cosmo: Cosmology, kmax: float = 50.0):
    """Linear total-matter P(k) at z = 0 from CAMB (Lewis, Challinor & Lasenby 2000), unnormalised.

    Massless neutrinos only (mnu = 0) and Omega_k from the Cosmology, so the background matches
    ``Cosmology`` up to CAMB's radiation, which it always includes.
    """
    import camb

    pars = camb.CAMBparams()
    pars.set_cosmology(H0=100.0 * cosmo.h, ombh2=cosmo.Omega_b * cosmo.h**2,
                       omch2=cosmo.Omega_c * cosmo.h**2, omk=cosmo.Omega_k, mnu=0.0,
                       num_massive_neutrinos=0, TCMB=cosmo.T_cmb)
    pars.InitPower.set_params(ns=cosmo.n_s, As=2e-9)
    pars.set_matter_power(redshifts=[0.0], kmax=kmax * cosmo.h)
    res = camb.get_results(pars)
    kh, _, pk = res.get_matter_power_spectrum(minkh=1e-4, maxkh=kmax, npoints=800)
    return np.asarray(kh), np.asarray(pk[0])


class LinearPower:
    """Linear matter power spectrum P(k) normalised to sigma_8.

    Parameters
    ----------
    cosmo : Cosmology
        Supplies Omega_m, Omega_b, h, n_s, sigma_8, T_cmb.
    model : {"auto", "camb", "eh98", "eh98-nowiggle"}
        "auto" uses CAMB when importable, else Eisenstein & Hu (1998) with wiggles.

    Notes
    -----
    P(k) = A k^n_s T(k)^2 for the EH98 models; for CAMB the tabulated spectrum is interpolated in
    log-log and extrapolated with the EH98 shape beyond its range (k < 1e-4 or k > 50 h/Mpc).
    A is fixed so that sigma(8 Mpc/h) = sigma_8 at z = 0.
    """

    def __init__(self, cosmo: Cosmology | None = None, model: str = "auto"):
        self.cosmo = cosmo or Cosmology()
        if model == "auto":
            model = "camb" if camb_available() else "eh98"
        if model not in ("camb", "eh98", "eh98-nowiggle"):
            raise ValueError(f"unknown power spectrum model {model!r}")
        self.model = model
        self._amp = 1.0
        self._amp = self.cosmo.sigma_8**2 / self.sigma(8.0) ** 2

    def _shape(self, k):
        k = np.asarray(k, dtype=float)
        eh = k**self.cosmo.n_s * eisenstein_hu_transfer(k, self.cosmo, self.model != "eh98-nowiggle") ** 2
        if self.model != "camb":
            return eh
        kt, pt = _camb_table(self.cosmo)
        # Match the EH shape to CAMB at the table ends for smooth extrapolation.
        eh_lo = kt[0] ** self.cosmo.n_s * eisenstein_hu_transfer(kt[0], self.cosmo) ** 2
        eh_hi = kt[-1] ** self.cosmo.n_s * eisenstein_hu_transfer(kt[-1], self.cosmo) ** 2
        inside = np.exp(np.interp(np.log(np.clip(k, kt[0], kt[-1])), np.log(kt), np.log(pt)))
        return np.where(k < kt[0], eh * pt[0] / eh_lo, np.where(k > kt[-1], eh * pt[-1] / eh_hi, inside))

    def __call__(self, k, z: float = 0.0):
        """P(k, z) in (Mpc/h)^3 for k in h/Mpc (linear theory, P(k, z) = P(k, 0) D1(z)^2)."""
        p = self._amp * self._shape(k)
        if z != 0.0:
            p = p * self.cosmo.growth_factor(1.0 / (1.0 + z)) ** 2
        return p

    def sigma(self, R, z: float = 0.0):
        """rms linear overdensity in top-hat spheres of comoving radius R (Mpc/h).

        sigma^2 = (1/2 pi^2) int k^3 P(k) W^2(kR) dln k, evaluated on 8192 points in ln k over
        1e-5 < k < 1e3 h/Mpc with Simpson's rule (converged to < 1e-6 for R > 0.1 Mpc/h).
        """
        R = np.atleast_1d(np.asarray(R, dtype=float))
        lnk = np.linspace(math.log(1e-5), math.log(1e3), 8192)
        k = np.exp(lnk)
        pk = self(k, z)
        integrand = k[None, :] ** 3 * pk[None, :] * tophat_window(k[None, :] * R[:, None]) ** 2
        s2 = integrate.simpson(integrand, x=lnk, axis=1) / (2.0 * math.pi**2)
        out = np.sqrt(s2)
        return out if out.size > 1 else float(out[0])

    def sigma_mass(self, M, z: float = 0.0):
        """sigma(M) for top-hat mass M in Msun/h (R = (3 M / (4 pi rho_m))^(1/3), Mpc/h)."""
        rho_m = self.cosmo.Omega_m * 2.77536627e11  # Msun/h per (Mpc/h)^3
        R = (3.0 * np.asarray(M, dtype=float) / (4.0 * math.pi * rho_m)) ** (1.0 / 3.0)
        return self.sigma(R, z)
