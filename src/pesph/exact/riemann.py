"""Exact Riemann solver for the one-dimensional ideal-gas Euler equations.

Follows Toro (2009), *Riemann Solvers and Numerical Methods for Fluid Dynamics*, 3rd ed.,
chapter 4: the pressure function f(p) = f_L(p) + f_R(p) + (u_R - u_L) (eqs. 4.5-4.8), a Newton
iteration for the star pressure p* (eq. 4.44) started from the primitive-variable guess (eq. 4.47),
the star velocity (eq. 4.9), the star densities behind shocks (eq. 4.50/4.57) and rarefactions
(eq. 4.53/4.60), and the sampling of the self-similar solution, fans included (section 4.5).

It provides the reference for the Sod shock tube of ``validation.md`` (gamma = 5/3 there; the
classic gamma = 1.4 numbers of Toro's Table 4.2 are a test of the same code). Units are whatever
consistent system the states are given in; u is specific internal energy P / ((gamma - 1) rho).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RiemannSolution:
    """The star region of an ideal-gas Riemann problem and a sampler of the full solution.

    Build with :func:`solve_riemann`; evaluate with :meth:`sample` or :meth:`__call__`.

    Attributes
    ----------
    rho_l, v_l, p_l, rho_r, v_r, p_r : float
        Left and right initial states (density, velocity, pressure).
    gamma : float
        Adiabatic index.
    p_star, v_star : float
        Pressure and velocity in the star region (Toro eqs. 4.9 and 4.44).
    rho_star_l, rho_star_r : float
        Densities left and right of the contact discontinuity.
    left_shock, right_shock : bool
        Whether the left/right wave is a shock (otherwise a rarefaction).
    """

    rho_l: float
    v_l: float
    p_l: float
    rho_r: float
    v_r: float
    p_r: float
    gamma: float
    p_star: float
    v_star: float
    rho_star_l: float
    rho_star_r: float
    left_shock: bool
    right_shock: bool

    # -- wave speeds ---------------------------------------------------------------------------
    @property
    def c_l(self) -> float:
        """Sound speed of the left state, sqrt(gamma P / rho)."""
        return float(np.sqrt(self.gamma * self.p_l / self.rho_l))

    @property
    def c_r(self) -> float:
        """Sound speed of the right state."""
        return float(np.sqrt(self.gamma * self.p_r / self.rho_r))

    def _shock_speed(self, side: str) -> float:
        """Shock speed S_L or S_R (Toro eqs. 4.52 and 4.59)."""
        g = self.gamma
        if side == "l":
            return self.v_l - self.c_l * np.sqrt(
                (g + 1) / (2 * g) * self.p_star / self.p_l + (g - 1) / (2 * g))
        return self.v_r + self.c_r * np.sqrt(
            (g + 1) / (2 * g) * self.p_star / self.p_r + (g - 1) / (2 * g))

    @property
    def shock_speed_left(self) -> float | None:
        """Speed of the left shock, or None if the left wave is a rarefaction."""
        return float(self._shock_speed("l")) if self.left_shock else None

    @property
    def shock_speed_right(self) -> float | None:
        """Speed of the right shock, or None if the right wave is a rarefaction."""
        return float(self._shock_speed("r")) if self.right_shock else None

    def wave_speeds(self) -> dict[str, float]:
        """Speeds of all wave edges (head/tail of fans, shocks, contact), for plots and masks."""
        g = self.gamma
        out: dict[str, float] = {"contact": self.v_star}
        if self.left_shock:
            out["left_shock"] = float(self._shock_speed("l"))
        else:
            c_star_l = self.c_l * (self.p_star / self.p_l) ** ((g - 1) / (2 * g))
            out["left_fan_head"] = self.v_l - self.c_l
            out["left_fan_tail"] = self.v_star - c_star_l
        if self.right_shock:
            out["right_shock"] = float(self._shock_speed("r"))
        else:
            c_star_r = self.c_r * (self.p_star / self.p_r) ** ((g - 1) / (2 * g))
            out["right_fan_head"] = self.v_r + self.c_r
            out["right_fan_tail"] = self.v_star + c_star_r
        return out

    # -- sampling ------------------------------------------------------------------------------
    def sample(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Density, velocity and pressure at similarity coordinates s = (x - x0) / t.

        Toro section 4.5 (Fig. 4.14 flow chart), vectorised over s.

        Parameters
        ----------
        s : array_like
            x/t values (velocity units).

        Returns
        -------
        rho, v, p : ndarray
            Primitive variables at each s.
        """
        s = np.asarray(s, dtype=float)
        g = self.gamma
        rho = np.empty_like(s)
        v = np.empty_like(s)
        p = np.empty_like(s)
        gm1g = (g - 1) / (g + 1)
        left = s <= self.v_star

        # Left of the contact.
        sl = s[left]
        rl, vl, pl = _side_profile(sl, self.rho_l, self.v_l, self.p_l, self.c_l, self.p_star,
                                   self.v_star, self.rho_star_l, self.left_shock, g, gm1g,
                                   sign=-1.0, shock_speed=self._shock_speed("l"))
        rho[left], v[left], p[left] = rl, vl, pl
        # Right of the contact: the mirror image of the left-side logic (sign = +1).
        sr = s[~left]
        rr, vr, pr = _side_profile(sr, self.rho_r, self.v_r, self.p_r, self.c_r, self.p_star,
                                   self.v_star, self.rho_star_r, self.right_shock, g, gm1g,
                                   sign=1.0, shock_speed=self._shock_speed("r"))
        rho[~left], v[~left], p[~left] = rr, vr, pr
        return rho, v, p

    def __call__(self, x: np.ndarray, t: float, x0: float = 0.0) -> dict[str, np.ndarray]:
        """Evaluate the solution at positions x and time t for a discontinuity initially at x0.

        Parameters
        ----------
        x : array_like
            Positions.
        t : float
            Time since the discontinuity was released (t >= 0; t = 0 gives the initial states).
        x0 : float
            Initial position of the discontinuity.

        Returns
        -------
        dict
            ``rho``, ``v``, ``P`` and ``u`` (specific internal energy P / ((gamma-1) rho)).
        """
        x = np.asarray(x, dtype=float)
        if t < 0:
            raise ValueError(f"t must be >= 0, got {t}")
        if t == 0:
            lft = x < x0
            rho = np.where(lft, self.rho_l, self.rho_r)
            v = np.where(lft, self.v_l, self.v_r)
            p = np.where(lft, self.p_l, self.p_r)
        else:
            rho, v, p = self.sample((x - x0) / t)
        return {"rho": rho, "v": v, "P": p, "u": p / ((self.gamma - 1.0) * rho)}


def _side_profile(s, rho_k, v_k, p_k, c_k, p_star, v_star, rho_star_k, is_shock, g, gm1g, sign,
                  shock_speed):
    """Sample one side of the contact (Toro section 4.5).

    ``sign`` is -1 for the left side and +1 for the right side: the right side is the left-side
    formula with velocities reflected, which keeps a single code path for both.
    """
    rho = np.full_like(s, rho_k)
    v = np.full_like(s, v_k)
    p = np.full_like(s, p_k)
    if is_shock:
        # Behind the shock (between shock and contact) the state is the star state.
        behind = sign * (s - shock_speed) < 0
        rho[behind], v[behind], p[behind] = rho_star_k, v_star, p_star
        return rho, v, p
    c_star = c_k * (p_star / p_k) ** ((g - 1) / (2 * g))
    head = v_k + sign * c_k
    tail = v_star + sign * c_star
    star = sign * (s - tail) < 0
    rho[star], v[star], p[star] = rho_star_k, v_star, p_star
    fan = (sign * (s - head) < 0) & ~star
    if np.any(fan):
        sf = s[fan]
        # Inside the fan: Toro eq. 4.56 (left, sign -1) and eq. 4.63 (right, sign +1).
        base = 2 / (g + 1) - sign * gm1g / c_k * (v_k - sf)
        rho[fan] = rho_k * base ** (2 / (g - 1))
        v[fan] = 2 / (g + 1) * (-sign * c_k + (g - 1) / 2 * v_k + sf)
        p[fan] = p_k * base ** (2 * g / (g - 1))
    return rho, v, p


def _pressure_function(p, rho_k, p_k, c_k, g):
    """Toro's f_K(p) and its derivative (eqs. 4.6-4.7 and 4.37)."""
    if p > p_k:  # shock
        a_k = 2 / ((g + 1) * rho_k)
        b_k = (g - 1) / (g + 1) * p_k
        sq = np.sqrt(a_k / (p + b_k))
        return (p - p_k) * sq, sq * (1 - 0.5 * (p - p_k) / (b_k + p))
    # rarefaction
    ratio = p / p_k
    f = 2 * c_k / (g - 1) * (ratio ** ((g - 1) / (2 * g)) - 1)
    df = 1 / (rho_k * c_k) * ratio ** (-(g + 1) / (2 * g))
    return f, df


def solve_riemann(rho_l: float, v_l: float, p_l: float, rho_r: float, v_r: float, p_r: float,
                  gamma: float = 5.0 / 3.0, tol: float = 1e-12,
                  max_iter: int = 100) -> RiemannSolution:
    """Solve the ideal-gas Riemann problem exactly.

    Newton-Raphson iteration on Toro's pressure function (Toro 2009, eqs. 4.5 and 4.44) for the star
    pressure p*, starting from the primitive-variable (PVRS) estimate of eq. 4.47 (floored at
    ``tol`` so it stays positive), iterated until the relative change
    2 |p_k - p_{k-1}| / (p_k + p_{k-1}) < tol (eq. 4.45).

    Parameters
    ----------
    rho_l, v_l, p_l : float
        Left state (density > 0, velocity, pressure > 0).
    rho_r, v_r, p_r : float
        Right state.
    gamma : float
        Adiabatic index (> 1).
    tol : float
        Relative convergence tolerance on p*.
    max_iter : int
        Iteration cap (Newton converges in a handful of steps for physical states).

    Returns
    -------
    RiemannSolution

    Raises
    ------
    ValueError
        For non-positive densities/pressures or if the data generate a vacuum (Toro eq. 4.40),
        which this solver does not treat.
    """
    if min(rho_l, rho_r, p_l, p_r) <= 0:
        raise ValueError("densities and pressures must be positive")
    if gamma <= 1:
        raise ValueError(f"gamma must exceed 1, got {gamma}")
    g = float(gamma)
    c_l = np.sqrt(g * p_l / rho_l)
    c_r = np.sqrt(g * p_r / rho_r)
    du = v_r - v_l
    if 2 / (g - 1) * (c_l + c_r) <= du:
        raise ValueError("initial data generate a vacuum (Toro eq. 4.40); not supported")

    # PVRS guess (Toro eq. 4.47).
    p = max(tol, 0.5 * (p_l + p_r) - 0.125 * du * (rho_l + rho_r) * (c_l + c_r))
    for _ in range(max_iter):
        f_l, df_l = _pressure_function(p, rho_l, p_l, c_l, g)
        f_r, df_r = _pressure_function(p, rho_r, p_r, c_r, g)
        p_new = p - (f_l + f_r + du) / (df_l + df_r)
        if p_new <= 0:  # Newton overshoot into p < 0: halve instead (keeps the iterate physical)
            p_new = 0.5 * p
        change = 2 * abs(p_new - p) / (p_new + p)
        p = p_new
        if change < tol:
            break
    else:
        raise RuntimeError("Riemann solver: Newton iteration for p* did not converge")

    f_l, _ = _pressure_function(p, rho_l, p_l, c_l, g)
    f_r, _ = _pressure_function(p, rho_r, p_r, c_r, g)
    v_star = 0.5 * (v_l + v_r) + 0.5 * (f_r - f_l)  # Toro eq. 4.9

    def star_density(rho_k, p_k):
        if p > p_k:  # shock: Rankine-Hugoniot (Toro eqs. 4.50, 4.57)
            r = p / p_k
            return rho_k * (r + (g - 1) / (g + 1)) / ((g - 1) / (g + 1) * r + 1)
        return rho_k * (p / p_k) ** (1 / g)  # isentropic (Toro eqs. 4.53, 4.60)

    return RiemannSolution(
        rho_l=float(rho_l), v_l=float(v_l), p_l=float(p_l),
        rho_r=float(rho_r), v_r=float(v_r), p_r=float(p_r), gamma=g,
        p_star=float(p), v_star=float(v_star),
        rho_star_l=float(star_density(rho_l, p_l)), rho_star_r=float(star_density(rho_r, p_r)),
        left_shock=bool(p > p_l), right_shock=bool(p > p_r),
    )
