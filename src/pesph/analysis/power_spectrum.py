"""Matter power spectrum of a periodic particle distribution or mesh field.

Estimator: P_hat(k) = V |delta_k|^2 / N_c^2 with delta_k = sum_x delta(x) exp(-i k.x) over the
N_c = n^3 mesh cells (V the box volume), averaged over spherical shells in |k|. For particles the
density is assigned by cloud-in-cell (reusing ``pesph.cosmology.pm.cic_assign``) and corrected as
in Jing (2005, ApJ 620, 559, eqs. 18-20), neglecting the aliasing of the signal:

    P(k) = [ P_raw(k) - P_shot * C(k) ] / W^2(k),
    W(k) = prod_i sinc^2(pi k_i / 2 k_N)                (CIC window; sinc x = sin x / x)
    C(k) = prod_i [1 - (2/3) sin^2(pi k_i / 2 k_N)]     (= sum_n W^2(k + 2 k_N n), Jing eq. 20)
    P_shot = V sum m^2 / (sum m)^2                      (Poisson shot noise; V/N for equal masses)

Units follow the inputs: positions and box in L, k in 1/L (angular), P in L^3 (comoving).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft

from pesph.cosmology.pm import cic_assign, cic_window, mesh_wavenumbers


def _bin_power(power, k, n_bins, k_min, k_max, log_bins, weights):
    edges = (np.geomspace(k_min, k_max, n_bins + 1) if log_bins
             else np.linspace(k_min, k_max, n_bins + 1))
    idx = np.digitize(k, edges) - 1
    ok = (idx >= 0) & (idx < n_bins)
    nmodes = np.bincount(idx[ok], weights=weights[ok], minlength=n_bins)
    psum = np.bincount(idx[ok], weights=(weights * power)[ok], minlength=n_bins)
    ksum = np.bincount(idx[ok], weights=(weights * k)[ok], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"k": ksum / nmodes, "power": psum / nmodes, "n_modes": nmodes, "edges": edges}


def _rfft_mode_weights(n):
    """Multiplicity of each rfftn mode in the full k space: 2 for 0 < kz < Nyquist, else 1."""
    w = np.full(n // 2 + 1, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    return w


def power_spectrum_mesh(delta, box_size: float, n_bins: int = 16, k_min: float | None = None,
                        k_max: float | None = None, log_bins: bool = False, workers: int = 1,
                        window=None, shot_noise: float = 0.0, shot_window=None):
    """Spherically binned power spectrum of a periodic overdensity mesh delta(x).

    Returns a dict: ``k`` (mean |k| of the modes in each bin), ``power``, ``n_modes`` (number of
    Fourier modes counting k and -k separately, so the fractional cosmic-variance error of a bin
    is sqrt(2 / n_modes)), ``edges``. ``window`` (on the rfftn grid) divides P_raw after the
    subtraction of ``shot_noise`` times ``shot_window`` (both optional).
    """
    n = delta.shape[0]
    dk = scipy.fft.rfftn(delta, workers=workers)
    p = box_size**3 * np.abs(dk) ** 2 / float(n**3) ** 2
    if shot_noise:
        p = p - shot_noise * (1.0 if shot_window is None else shot_window)
    if window is not None:
        p = p / window
    kx, ky, kz = mesh_wavenumbers(n, box_size)
    k = np.sqrt(kx**2 + ky**2 + kz**2)
    weights = np.broadcast_to(_rfft_mode_weights(n)[None, None, :], k.shape)
    k_f = 2.0 * math.pi / box_size
    k_min = k_f * 0.5 if k_min is None else k_min
    k_max = k_f * (n // 2) if k_max is None else k_max
    res = _bin_power(p.ravel(), k.ravel(), n_bins, k_min, k_max, log_bins, weights.ravel())
    return res


def shot_noise_window(n: int):
    """C(k) = prod_i [1 - (2/3) sin^2(k_i Delta / 2)] on the rfftn grid (Jing 2005 eq. 20, CIC)."""
    m = scipy.fft.fftfreq(n)
    mz = scipy.fft.rfftfreq(n)
    c = lambda x: 1.0 - 2.0 / 3.0 * np.sin(math.pi * x) ** 2  # noqa: E731
    return c(m)[:, None, None] * c(m)[None, :, None] * c(mz)[None, None, :]


def power_spectrum(pos, mass, box_size: float, n_mesh: int = 64, n_bins: int = 16,
                   subtract_shot_noise: bool = True, deconvolve: bool = True, k_max: float | None = None,
                   log_bins: bool = False, workers: int = 1):
    """Matter power spectrum of particles in a periodic box (CIC, Jing 2005 corrections).

    Parameters
    ----------
    pos : (N, 3) array
        Comoving positions.
    mass : float or (N,) array
        Particle masses (mass-weighted density contrast).
    box_size : float
        Comoving box side; k is returned in 2 pi / (that unit), P in (that unit)^3.
    subtract_shot_noise : bool
        Subtract the Poisson shot noise V sum m^2 / (sum m)^2 (times C(k), see module doc). Do
        not subtract it for a lattice (unevolved initial conditions), which has no Poisson noise.
    """
    pos = np.asarray(pos, dtype=float)
    m = np.broadcast_to(np.asarray(mass, dtype=float), (len(pos),))
    rho = cic_assign(pos, m, n_mesh, box_size)
    return power_spectrum_of_density(rho, np.sum(m), np.sum(m**2), box_size, n_bins=n_bins,
                                     subtract_shot_noise=subtract_shot_noise,
                                     deconvolve=deconvolve, k_max=k_max, log_bins=log_bins,
                                     workers=workers)


def power_spectrum_of_density(rho, sum_m: float, sum_m2: float, box_size: float, n_bins: int = 16,
                              subtract_shot_noise: bool = True, deconvolve: bool = True,
                              k_max: float | None = None, log_bins: bool = False, workers: int = 1):
    """:func:`power_spectrum` from the CIC density mesh ``rho`` of the particles and the sums of
    their masses and squared masses (so that the assignment can be made chunk by chunk)."""
    n_mesh = rho.shape[0]
    delta = rho / rho.mean() - 1.0
    shot = box_size**3 * sum_m2 / sum_m ** 2 if subtract_shot_noise else 0.0
    window = cic_window(n_mesh) ** 2 if deconvolve else None
    res = power_spectrum_mesh(delta, box_size, n_bins=n_bins, k_max=k_max, log_bins=log_bins,
                              workers=workers, window=window, shot_noise=shot,
                              shot_window=shot_noise_window(n_mesh))
    res["shot_noise"] = shot
    return res
