"""Friedmann-Lemaitre background, GADGET drift/kick factors and linear growth.

Units
-----
The internal unit system is kpc, 1e10 Msun, km/s (time unit kpc/(km/s) = 0.9778 Gyr). Cosmological
runs use the *h-scaled* variant of it, as GADGET does: lengths in kpc/h, masses in 1e10 Msun/h,
velocities in km/s, so the time unit is 0.9778 Gyr/h and H0 = 0.1 (km/s)/(kpc/h) independently of h
(``Cosmology.H0_internal(h_scaled=True)``). Without h-scaling H0 = 0.1 h km/s/kpc. See
docs/cosmology.md for the full convention.

Frames: x is comoving, the engine's velocity variable is w = a^2 dx/dt (GADGET-2 convention,
Springel 2005, MNRAS 364, 1105, section 3.1); peculiar velocity v_pec = a dx/dt = w / a.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pesph import units
from pesph.config.sections import Cosmology as _CosmologySection

_SECTION = _CosmologySection()  # defaults of the parameter file's Cosmology section

#: Newton's constant in kpc (km/s)^2 / (1e10 Msun) (identical in the h-scaled system, where the
#: factors of h cancel: [L] = kpc/h, [M] = 1e10 Msun/h).
G_INTERNAL = units.DEFAULT_UNITS.G
#: Time unit kpc/(km/s) in Gyr.
TIME_UNIT_GYR = units.DEFAULT_UNITS.time_s / units.GYR
#: Critical density today in internal h-scaled units (1e10 Msun/h)/(kpc/h)^3 = 3 H0^2/(8 pi G)
#: with H0 = 0.1; multiply by h^2 for the non-h-scaled system.
RHO_CRIT_H_SCALED = 3.0 * 0.1**2 / (8.0 * math.pi * G_INTERNAL)


@dataclasses.dataclass(frozen=True)
class Cosmology:
    """Lambda-CDM parameters (defaults: the cosmology of Huang et al. 2019, section 4.2).

    The density parameters and h default to those of the parameter file's ``Cosmology`` section.

    Parameters
    ----------
    Omega_m, Omega_L, Omega_b, Omega_r : float
        Density parameters today of matter (dark matter + baryons), the cosmological constant,
        baryons and radiation. Curvature Omega_k = 1 - Omega_m - Omega_L - Omega_r.
    h : float
        H0 / (100 km/s/Mpc).
    n_s, sigma_8 : float
        Primordial spectral index and rms linear overdensity in 8 Mpc/h top-hat spheres at z = 0.
    T_cmb : float
        CMB temperature today in K (Fixsen 2009).
    """

    Omega_m: float = _SECTION.Omega_m
    Omega_L: float = _SECTION.Omega_L
    Omega_b: float = _SECTION.Omega_b
    h: float = _SECTION.h
    Omega_r: float = _SECTION.Omega_r
    n_s: float = 0.96
    sigma_8: float = 0.8
    T_cmb: float = units.T_CMB0

    @property
    def Omega_k(self) -> float:
        """Curvature density parameter today, 1 - Omega_m - Omega_L - Omega_r."""
        return 1.0 - self.Omega_m - self.Omega_L - self.Omega_r

    @property
    def Omega_c(self) -> float:
        """Cold dark matter density parameter Omega_m - Omega_b."""
        return self.Omega_m - self.Omega_b

    def H0_internal(self, h_scaled: bool = True) -> float:
        """H0 in internal units: 0.1 (km/s)/(kpc/h) if ``h_scaled`` else 0.1 h (km/s)/kpc."""
        h100 = units.DEFAULT_UNITS.hubble_100()
        return h100 if h_scaled else h100 * self.h

    def rho_crit0(self, h_scaled: bool = True) -> float:
        """Critical density today 3 H0^2 / (8 pi G), in (1e10 Msun/h)/(kpc/h)^3 (or without h)."""
        return RHO_CRIT_H_SCALED * (1.0 if h_scaled else self.h**2)

    def E(self, a):
        """Dimensionless Hubble rate E(a) = H(a)/H0 (Friedmann equation; Peebles 1993 eq. 13.3).

        E^2 = Omega_r a^-4 + Omega_m a^-3 + Omega_k a^-2 + Omega_L.
        """
        a = np.asarray(a, dtype=float)
        return np.sqrt(self.Omega_r / a**4 + self.Omega_m / a**3 + self.Omega_k / a**2 + self.Omega_L)

    def dlnE_dlna(self, a):
        """Logarithmic derivative d ln E / d ln a of the Friedmann rate (dimensionless)."""
        a = np.asarray(a, dtype=float)
        num = -4 * self.Omega_r / a**4 - 3 * self.Omega_m / a**3 - 2 * self.Omega_k / a**2
        return 0.5 * num / self.E(a) ** 2

    def H(self, a, h_scaled: bool = True):
        """Hubble rate H(a) = H0 E(a) in internal units (km/s per kpc/h, or per kpc)."""
        return self.H0_internal(h_scaled) * self.E(a)

    def Omega_m_a(self, a):
        """Matter density parameter at a: Omega_m a^-3 / E(a)^2."""
        a = np.asarray(a, dtype=float)
        return self.Omega_m / a**3 / self.E(a) ** 2

    # ----------------------------------------------------------------- linear growth
    def _growth_integral(self, a):
        """I(a) = int_0^a da' / (a' E(a'))^3 (dimensionless), by adaptive quadrature.

        Near a = 0 the integrand behaves as a^(3/2) Omega_m^(-3/2) (matter era), integrable.
        """
        from scipy import integrate  # on first use (pesph._lazy: the resident set of every run)

        a = np.atleast_1d(np.asarray(a, dtype=float))
        f = lambda x: 1.0 / (x * self.E(x)) ** 3  # noqa: E731
        out = np.array([integrate.quad(f, 0.0, ai, epsabs=0.0, epsrel=1e-11, limit=200)[0] for ai in a])
        return out

    def growth_factor(self, a, normalise: str = "today"):
        """Linear growing-mode factor D1(a) (Heath 1977; Peebles 1980 eq. 10.12).

        D1(a) = (5 Omega_m / 2) E(a) int_0^a da' / (a' E(a'))^3, exact for matter + Lambda +
        curvature; radiation is ignored here (Omega_r only changes E in that formula, which is then
        an approximation; the error is ~Omega_r/Omega_m a^-1 at a > 1e-2, i.e. < 1e-2 for
        standard Omega_r). With this prefactor D1 -> a deep in matter domination.

        Parameters
        ----------
        a : float or array
            Scale factor.
        normalise : {"today", "matter"}
            "today": D1(1) = 1; "matter": D1 ~ a early on (the raw integral solution).
        """
        a_arr = np.asarray(a, dtype=float)
        d = 2.5 * self.Omega_m * self.E(a_arr.ravel()) * self._growth_integral(a_arr.ravel())
        if normalise == "today":
            d = d / (2.5 * self.Omega_m * self.E(1.0) * self._growth_integral(1.0)[0])
        elif normalise != "matter":
            raise ValueError(f"normalise must be 'today' or 'matter', not {normalise!r}")
        return d.reshape(a_arr.shape) if a_arr.ndim else float(d[0])

    def growth_rate(self, a):
        """Linear growth rate f1 = d ln D1 / d ln a (dimensionless).

        From differentiating the integral solution of ``growth_factor``:
        f1 = d ln E/d ln a + 1 / (a^2 E^3 I(a)), I = int_0^a da'/(a'E)^3.
        """
        a_arr = np.asarray(a, dtype=float)
        av = a_arr.ravel()
        f = self.dlnE_dlna(av) + 1.0 / (av**2 * self.E(av) ** 3 * self._growth_integral(av))
        return f.reshape(a_arr.shape) if a_arr.ndim else float(f[0])

    def growth_factor_2lpt(self, a, method: str = "fit"):
        """Second-order growth factor D2(a) in the convention x = q - D1 grad phi1 + D2 grad phi2.

        "fit": D2 = -(3/7) D1^2 Omega_m(a)^(-1/143) (Bouchet et al. 1995, A&A 296, 575, eq. 44
        with the fit of their eq. 45); "ode": integrate (in ln a, primes d/dln a)
        D2'' + (2 + dlnE/dlna) D2' - (3/2) Omega_m(a) D2 = -(3/2) Omega_m(a) D1^2
        (Scoccimarro 1998, MNRAS 299, 1097, eq. A2 rewritten in ln a) from the matter-era solution
        D2 = -(3/7) D1^2. D1 is normalised to D1(1) = 1, so D2 is too (consistent units).
        """
        a_arr = np.asarray(a, dtype=float)
        d1 = np.asarray(self.growth_factor(a_arr, "today"))
        if method == "fit":
            return -3.0 / 7.0 * d1**2 * self.Omega_m_a(a_arr) ** (-1.0 / 143.0)
        if method != "ode":
            raise ValueError("method must be 'fit' or 'ode'")
        return self._d2_ode(a_arr)

    def _d2_ode(self, a_arr):
        """ODE solution for D1 and D2 in ln a (both first-order systems, see growth_factor_2lpt)."""
        a_ini = min(1e-3, 0.1 * float(np.min(a_arr)))
        norm = self.growth_factor(1.0, "matter")

        def rhs(lna, y):
            a = math.exp(lna)
            om = float(self.Omega_m_a(a))
            damp = 2.0 + float(self.dlnE_dlna(a))
            d1, d1p, d2, d2p = y
            return [d1p, -damp * d1p + 1.5 * om * d1, d2p, -damp * d2p + 1.5 * om * (d2 - d1**2)]

        # Growing-mode matter-era start: D1 = a, D2 = -3/7 a^2 (EdS exact solutions).
        d1i = self.growth_factor(a_ini, "matter")
        f1i = self.growth_rate(a_ini)
        y0 = [d1i, f1i * d1i, -3.0 / 7.0 * d1i**2, -6.0 / 7.0 * d1i**2 * f1i]
        grid = np.log(np.sort(np.unique(a_arr.ravel())))
        from scipy import integrate

        sol = integrate.solve_ivp(rhs, (math.log(a_ini), max(grid[-1], 0.0)), y0, t_eval=grid,
                                  rtol=1e-10, atol=1e-14, method="DOP853")
        d2 = np.interp(np.log(a_arr.ravel()), grid, sol.y[2]) / norm**2
        return d2.reshape(a_arr.shape) if a_arr.ndim else float(d2[0])

    def growth_rate_2lpt(self, a):
        """Second-order growth rate f2 = d ln D2/d ln a ~ 2 Omega_m(a)^(6/11) (Bouchet et al. 1995)."""
        return 2.0 * np.asarray(self.Omega_m_a(a)) ** (6.0 / 11.0)

    # ----------------------------------------------------------------- times
    def cosmic_time(self, a, h_scaled: bool = True):
        """Cosmic time t(a) = int_0^a da'/(a' H(a')) in internal time units (kpc/h / (km/s))."""
        from scipy import integrate

        a = np.atleast_1d(np.asarray(a, dtype=float))
        f = lambda x: 1.0 / (x * self.E(x))  # noqa: E731
        t = np.array([integrate.quad(f, 0.0, ai, epsrel=1e-11, limit=200)[0] for ai in a])
        return t / self.H0_internal(h_scaled)


class TimeIntegrationFactors:
    """Cumulative tables of the GADGET comoving drift and kick factors (Springel 2005, sec. 3.1).

    With x comoving and w = a^2 dx/dt, a leapfrog from a0 to a1 uses
    drift  int da / (a^3 H)  (dx = w * drift),
    gravity kick  int da / (a^2 H)  (dw = -grad phi_comoving * gkick),
    hydro kick  int da / (a^(3 gamma - 2) H)  (dw = acc_hydro_comoving * hkick),
    in internal time units times a-powers (H in internal units, h-scaled by default).

    Implementation: on a uniform grid in ln a each integrand, written as g(ln a) = a^(1-p)/H(a),
    is integrated interval by interval with 8-point Gauss-Legendre (exact for polynomials of degree
    15; on these smooth integrands with 1024 nodes over ln(1e-3)..ln(1) the error per interval is at
    rounding level) and cumulated. A factor between arbitrary a0, a1 is the table difference between
    the nodes inside [a0, a1] plus Gauss-Legendre integrals of the two partial end intervals, so it
    has rounding-level *relative* accuracy for long and for very short steps alike. Measured against
    scipy.integrate.quad (epsrel 1e-13): max relative error < 1e-12 (tests/test_cosmo_background.py).
    The C++ engine can use ``as_arrays()`` the same way (table plus end-interval quadrature) or a
    plain linear interpolation of the table (relative error ~ (dlna)^2/8 ~ 6e-6 per cumulative value).
    """

    def __init__(self, cosmo: Cosmology, a_min: float = 1e-3, a_max: float = 1.0,
                 n_nodes: int = 1024, gamma: float = 5.0 / 3.0, h_scaled: bool = True):
        self.cosmo = cosmo
        self.gamma = gamma
        self.h_scaled = h_scaled
        self.a_min, self.a_max = float(a_min), float(a_max)
        self.lna = np.linspace(math.log(a_min), math.log(a_max), int(n_nodes))
        self._powers = {"drift": 3.0, "gravkick": 2.0, "hydrokick": 3.0 * gamma - 2.0}
        self.tables = {name: self._cumulate(name) for name in self._powers}

    def integrand(self, name: str, lna):
        """g(ln a) = a^(1-p) / H(a): the integrand of factor ``name`` in the variable ln a."""
        a = np.exp(lna)
        return a ** (1.0 - self._powers[name]) / self.cosmo.H(a, self.h_scaled)

    def _cumulate(self, name):
        x, w = np.polynomial.legendre.leggauss(8)
        lo, hi = self.lna[:-1], self.lna[1:]
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        pts = mid[:, None] + half[:, None] * x[None, :]
        seg = half * (self.integrand(name, pts) @ w)
        return np.concatenate([[0.0], np.cumsum(seg)])

    def _gauss(self, name, lo, hi):
        """8-point Gauss-Legendre integral of g over [lo, hi] in ln a (lo, hi arrays)."""
        x, w = np.polynomial.legendre.leggauss(8)
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        pts = mid[..., None] + half[..., None] * x
        return half * (self.integrand(name, pts) @ w)

    def _node_index(self, lna):
        if np.any(lna < self.lna[0] - 1e-12) or np.any(lna > self.lna[-1] + 1e-12):
            raise ValueError(f"a outside the tabulated range [{self.a_min}, {self.a_max}]")
        dl = self.lna[1] - self.lna[0]
        return np.clip(((lna - self.lna[0]) / dl).astype(int), 0, len(self.lna) - 2)

    def cumulative(self, name: str, a):
        """F(a) = int_{a_min}^{a} integrand: table value at the node below a plus Gauss-Legendre."""
        lna = np.log(np.asarray(a, dtype=float))
        i = self._node_index(lna)
        return self.tables[name][i] + self._gauss(name, self.lna[i], lna)

    def factor(self, name: str, a0, a1):
        """int_{a0}^{a1} da / (a^p H(a)) for ``name`` in {"drift", "gravkick", "hydrokick"}.

        Evaluated as a Gauss-Legendre piece from a0 to the next node, the table difference between
        nodes, and a Gauss-Legendre piece to a1 (or one Gauss-Legendre integral when both ends lie
        in one node interval), so that short steps keep full relative accuracy instead of losing it
        to cancellation between two large cumulative values.
        """
        l0, l1 = np.broadcast_arrays(np.log(np.asarray(a0, dtype=float)),
                                     np.log(np.asarray(a1, dtype=float)))
        sign = np.where(l1 >= l0, 1.0, -1.0)
        lo, hi = np.minimum(l0, l1), np.maximum(l0, l1)
        i0, i1 = self._node_index(lo), self._node_index(hi)
        T = self.tables[name]
        n_up = np.minimum(i0 + 1, len(T) - 1)
        split = (self._gauss(name, lo, self.lna[n_up]) + (T[i1] - T[n_up])
                 + self._gauss(name, self.lna[i1], hi))
        return sign * np.where(i0 == i1, self._gauss(name, lo, hi), split)

    def drift(self, a0, a1):
        """Drift factor int_{a0}^{a1} da / (a^3 H) (Springel 2005 eq. 36; x comoving, w = a^2 xdot)."""
        return self.factor("drift", a0, a1)

    def gravkick(self, a0, a1):
        """Gravity kick factor int_{a0}^{a1} da / (a^2 H) (Springel 2005 eq. 37)."""
        return self.factor("gravkick", a0, a1)

    def hydrokick(self, a0, a1):
        """Hydro kick factor int_{a0}^{a1} da / (a^(3 gamma - 2) H) (Springel 2005 sec. 3.1)."""
        return self.factor("hydrokick", a0, a1)

    def as_arrays(self) -> dict:
        """The tables (ln a nodes and cumulative factors) for handing to the C++ engine."""
        return {"ln_a": self.lna.copy(), **{k: v.copy() for k, v in self.tables.items()}}


def initial_gas_temperature(cosmo: Cosmology, z: float, z_decouple: float = 150.0) -> float:
    """Gas temperature at redshift z from a simple adiabatic history (K).

    The gas is assumed thermally coupled to the CMB, T = T_cmb (1 + z), until z_decouple ~ 150
    (Compton decoupling; Peebles 1993 sec. 6.d), then adiabatic for a monatomic ideal gas at the mean
    density, T proportional to rho^(2/3) ~ (1+z)^2. Accurate to ~10-20 per cent against RECFAST-type
    thermal histories at 30 < z < 200, which is adequate: the initial gas pressure is dynamically
    negligible on the resolved scales.
    """
    if z >= z_decouple:
        return cosmo.T_cmb * (1.0 + z)
    return cosmo.T_cmb * (1.0 + z_decouple) * ((1.0 + z) / (1.0 + z_decouple)) ** 2


def internal_energy_from_temperature(T, mu: float = 4.0 / (1.0 + 3.0 * 0.76), gamma: float = 5.0 / 3.0):
    """Specific internal energy u = k T / ((gamma - 1) mu m_p) in (km/s)^2.

    Default mu = 4/(1 + 3 X) for neutral primordial gas with hydrogen mass fraction X = 0.76.
    """
    u_cgs = units.K_BOLTZMANN * np.asarray(T) / ((gamma - 1.0) * mu * units.M_PROTON)
    return u_cgs / units.KM_PER_S**2
