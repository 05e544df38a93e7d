"""Cosmological initial conditions: Gaussian random field and Zel'dovich / 2LPT displacements.

Conventions (see docs/cosmology.md)
-----------------------------------
* Lengths in comoving kpc/h, masses in 1e10 Msun/h, velocities in km/s (GADGET h-scaled units).
* Lagrangian positions q on a regular grid: dark matter at q = (i + 1/2) Delta, gas (optional)
  shifted by half a cell, q = (i + 1) Delta (mod L), so the two species interleave.
* Displacements (Scoccimarro 1998, MNRAS 299, 1097; Crocce, Pueblas & Scoccimarro 2006, eqs. 2-5):
      x = q - D1 grad phi1 + D2 grad phi2,
      lap phi1 = delta(q)  (linear density field normalised to z = 0, D1(1) = 1),
      lap phi2 = sum_{i>j} [phi1_,ii phi1_,jj - (phi1_,ij)^2],
  with D2 = -(3/7) D1^2 Omega_m(a)^(-1/143) (Bouchet et al. 1995). Zel'dovich (1970) keeps only
  the first-order term.
* Peculiar velocities v_pec = a dx/dt = a H(a) [-f1 D1 grad phi1 + f2 D2 grad phi2], f1, f2 the
  logarithmic growth rates (Bouchet et al. 1995).
* The HDF5 'Velocities' dataset follows the GADGET-2 file convention u = v_pec / sqrt(a)
  (= a^(1/2) dx/dt; GADGET-2 user guide sec. 6: v_pec = sqrt(a) u). The engine's internal variable
  is w = a^2 dx/dt = a v_pec = a^(3/2) u.

The random field is drawn as real-space white noise from ``numpy.random.default_rng(seed)`` and
transformed with a real FFT, so Hermitian symmetry holds by construction and a seed reproduces the
same field bit for bit. Modes with any component at the Nyquist frequency and the k = 0 mode are
set to zero (the Nyquist derivative of a real field is ill-defined).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.fft

from .background import Cosmology, initial_gas_temperature, internal_energy_from_temperature
from .pm import mesh_wavenumbers
from .power import LinearPower


def gaussian_random_field_k(n: int, box_size: float, power, seed: int, workers: int = 1):
    """Fourier coefficients delta_k (rfftn layout) of a Gaussian random field.

    The discrete field delta(x) = irfftn(delta_k) has <|delta_k|^2> = P(k) n^6 / V, i.e. the
    estimator P_hat(k) = V |delta_k|^2 / n^6 is unbiased (V = box_size^3).

    Parameters
    ----------
    n : int
        Grid cells per dimension.
    box_size : float
        Comoving box side in the length unit of ``power``'s inverse k (e.g. kpc/h).
    power : callable
        P(k) for angular k (same length unit), returning (length)^3.
    seed : int
        Seed of ``numpy.random.default_rng``: white noise is drawn in real space, in C order.
    """
    rng = np.random.default_rng(seed)
    white = rng.standard_normal((n, n, n))
    w_k = scipy.fft.rfftn(white, workers=workers)  # <|w_k|^2> = n^3
    kx, ky, kz = mesh_wavenumbers(n, box_size)
    k = np.sqrt(kx**2 + ky**2 + kz**2)
    amp = np.zeros_like(k)
    nz = k > 0
    amp[nz] = np.sqrt(power(k[nz]) * n**3 / box_size**3)
    delta_k = w_k * amp
    _zero_nyquist(delta_k, n)
    return delta_k


def _zero_nyquist(field_k, n):
    """Zero k = 0 and every mode with a component at the Nyquist index (even n)."""
    field_k[0, 0, 0] = 0.0
    if n % 2 == 0:
        h = n // 2
        field_k[h, :, :] = 0.0
        field_k[:, h, :] = 0.0
        field_k[:, :, -1] = 0.0


@dataclass
class LPTFields:
    """Lagrangian fields on the grid at unit growth (D1 = 1): delta(q), psi1 = -grad phi1 and
    grad phi2 (both (3, n, n, n)), in comoving box length units; optional for the gas lattice.

    Sample [i, j, k] belongs to the dark-matter particle with Lagrangian position (i, j, k) + 1/2
    cells (the realisation is defined up to that uniform translation); the ``*_gas`` samples are
    the same field half a cell further along (1, 1, 1), at the gas particle's q."""

    delta: np.ndarray
    psi1: np.ndarray
    grad_phi2: np.ndarray | None
    psi1_gas: np.ndarray | None = None
    grad_phi2_gas: np.ndarray | None = None


def _resize_k(field_k, m, n_band):
    """Copy the modes |k_i| < n_band/2 of an rfftn array into a zeroed m^3 rfftn array.

    Used both to zero-pad (m > n) and to truncate back (m < n); the Nyquist planes of the band
    stay zero, as the generator keeps them.
    """
    n = field_k.shape[0]
    h = n_band // 2
    out = np.zeros((m, m, m // 2 + 1), dtype=complex)
    src = (slice(0, h), slice(n - h + 1, n))
    dst = (slice(0, h), slice(m - h + 1, m))
    for sx, dx in zip(src, dst):
        for sy, dy in zip(src, dst):
            out[dx, dy, :h] = field_k[sx, sy, :h]
    return out


def _second_order_source_k(delta_k, kv, inv_k2, dealias, workers):
    """Fourier transform of sum_{i>j}[phi1_,ii phi1_,jj - phi1_,ij^2] (Scoccimarro 1998 eq. A2).

    The products are formed in real space. With ``dealias`` they are evaluated on a grid padded to
    m = 3n/2 per dimension (Orszag 1971 "3/2 rule"): the factors are band-limited to |k_i| < n/2,
    their products to |k_i| < n, and on the padded grid aliases of those land outside the retained
    band, so the retained modes of the source are exact. Without it (as in most 2LPT codes) modes
    beyond the Nyquist frequency fold back; they change the low-k second-order field by ~5 % at
    k < k_Nyquist/4 for a CDM spectrum sampled to the grid scale (measured, 32^3 at 50 Mpc/h).
    """
    n = delta_k.shape[0]
    m = 3 * n // 2 if dealias else n
    s = (m, m, m)
    scale = (m / n) ** 3  # irfftn normalises by the grid size: keep real-space amplitudes
    d = {}
    for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)):
        dij_k = kv[i] * kv[j] * delta_k * inv_k2
        if dealias:
            dij_k = _resize_k(dij_k, m, n)
        d[i, j] = scipy.fft.irfftn(dij_k, s=s, workers=workers) * scale
    src = (d[0, 0] * d[1, 1] + d[0, 0] * d[2, 2] + d[1, 1] * d[2, 2]
           - d[0, 1] ** 2 - d[0, 2] ** 2 - d[1, 2] ** 2)
    del d
    src_k = scipy.fft.rfftn(src, workers=workers) / scale
    return _resize_k(src_k, n, n) if dealias else src_k


def lpt_fields(delta_k, box_size: float, second_order: bool = True, gas_shift: bool = False,
               dealias: bool = True, workers: int = 1) -> LPTFields:
    """First- and second-order Lagrangian displacement fields from delta_k.

    psi1_k = i k delta_k / k^2 (= -i k phi1_k, phi1_k = -delta_k / k^2). The second-order source
    sum_{i>j}[phi1_,ii phi1_,jj - phi1_,ij^2] is formed in real space from the six second
    derivatives (phi1_,ij)_k = k_i k_j delta_k / k^2 (Scoccimarro 1998 eq. A2 notation), on a
    3/2-padded grid when ``dealias`` (see ``_second_order_source_k``), then phi2_k = -source_k / k^2
    and grad phi2 via i k. With ``gas_shift`` the same fields are also
    evaluated at q + Delta/2 (1,1,1) by the exact Fourier shift exp(i k . Delta/2).
    """
    n = delta_k.shape[0]
    s = (n, n, n)
    kv = mesh_wavenumbers(n, box_size)
    k2 = kv[0] ** 2 + kv[1] ** 2 + kv[2] ** 2
    k2[0, 0, 0] = 1.0
    inv_k2 = 1.0 / k2
    inv_k2[0, 0, 0] = 0.0
    irfft = lambda f: scipy.fft.irfftn(f, s=s, workers=workers)  # noqa: E731
    shift = None
    if gas_shift:
        half = 0.5 * box_size / n
        shift = np.exp(1j * (kv[0] + kv[1] + kv[2]) * half)
    delta = irfft(delta_k)
    psi1_k = [1j * kv[i] * delta_k * inv_k2 for i in range(3)]
    psi1 = np.stack([irfft(p) for p in psi1_k])
    psi1_gas = np.stack([irfft(p * shift) for p in psi1_k]) if gas_shift else None
    del psi1_k
    gphi2 = gphi2_gas = None
    if second_order:
        src_k = _second_order_source_k(delta_k, kv, inv_k2, dealias, workers)
        _zero_nyquist(src_k, n)
        phi2_k = -src_k * inv_k2
        gphi2 = np.stack([irfft(1j * kv[i] * phi2_k) for i in range(3)])
        if gas_shift:
            gphi2_gas = np.stack([irfft(1j * kv[i] * phi2_k * shift) for i in range(3)])
    return LPTFields(delta, psi1, gphi2, psi1_gas, gphi2_gas)


def lattice(n: int, box_size: float, offset: float = 0.5):
    """Regular lattice positions (n^3, 3) at (i + offset) Delta, C order (x slowest)."""
    g = (np.arange(n) + offset) * (box_size / n)
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)


def make_cosmological_ics(box_mpc_h: float = 50.0, n: int = 32, z_start: float = 100.0,
                          cosmo: Cosmology | None = None, gas: bool = False, seed: int = 12345,
                          zeldovich: bool = False, power_model: str = "auto", workers: int = 1,
                          return_fields: bool = False):
    """Particles and header of a periodic LambdaCDM box (GADGET h-scaled units, see module doc).

    Parameters
    ----------
    box_mpc_h : float
        Box side in comoving Mpc/h (stored as kpc/h).
    n : int
        Particles per dimension and species (n^3 dark matter, plus n^3 gas with ``gas``).
    z_start : float
        Starting redshift.
    cosmo : Cosmology
        Default: Huang et al. 2019 sec. 4.2 (Omega_m 0.3, Omega_L 0.7, h 0.7, Omega_b 0.045,
        n_s 0.96, sigma_8 0.8).
    gas : bool
        Add gas particles (PartType0) on the half-cell-shifted lattice; the mass per cell is split
        by Omega_b / Omega_m. Without gas the dark matter carries the full Omega_m.
    seed : int
        Random seed of the white noise.
    zeldovich : bool
        First order only (Zel'dovich 1970) instead of 2LPT.
    power_model : str
        ``LinearPower`` model ("auto": CAMB if importable, else EH98).

    Returns
    -------
    particles : dict
        {"PartType1": {...}, "PartType0": {...}} with Coordinates (comoving kpc/h, in [0, L)),
        Velocities (u = v_pec / sqrt(a), km/s), ParticleIDs (uint64, DM 1..n^3 then gas),
        Masses (1e10 Msun/h) and, for gas, InternalEnergy ((km/s)^2).
    header : dict
        GADGET header attributes (BoxSize, Time, Redshift, Omega0, OmegaLambda, OmegaBaryon,
        HubbleParam, MassTable, NumPart_*...).
    fields : LPTFields, only with ``return_fields``.
    """
    if n % 2:
        raise ValueError(f"n must be even (Nyquist handling and the 3/2 dealiasing), got {n}")
    cosmo = cosmo or Cosmology()
    L = 1e3 * box_mpc_h  # kpc/h
    a = 1.0 / (1.0 + z_start)
    plin = LinearPower(cosmo, power_model)
    # P(k) in (kpc/h)^3 for k in h/kpc: k_Mpc = 1e3 k_kpc, P_kpc = 1e9 P_Mpc.
    power = lambda k: 1e9 * plin(1e3 * k)  # noqa: E731
    delta_k = gaussian_random_field_k(n, L, power, seed, workers)
    f = lpt_fields(delta_k, L, second_order=not zeldovich, gas_shift=gas, workers=workers)
    del delta_k
    d1, f1 = cosmo.growth_factor(a), cosmo.growth_rate(a)
    d2, f2 = float(cosmo.growth_factor_2lpt(a)), float(cosmo.growth_rate_2lpt(a))
    aH = a * cosmo.H(a)  # km/s per (kpc/h), h-scaled
    vfac = 1.0 / math.sqrt(a)  # GADGET file velocity u = v_pec / sqrt(a)

    def displace(q, psi1, gphi2):
        disp = d1 * psi1.reshape(3, -1).T
        vel = f1 * d1 * psi1.reshape(3, -1).T
        if gphi2 is not None:
            disp += d2 * gphi2.reshape(3, -1).T
            vel += f2 * d2 * gphi2.reshape(3, -1).T
        return np.mod(q + disp, L), aH * vel * vfac

    rho_m = cosmo.Omega_m * cosmo.rho_crit0()
    m_cell = rho_m * (L / n) ** 3
    m_gas = m_cell * cosmo.Omega_b / cosmo.Omega_m if gas else 0.0
    m_dm = m_cell - m_gas
    n3 = n**3
    pos, vel = displace(lattice(n, L, 0.5), f.psi1, f.grad_phi2)
    particles = {"PartType1": {"Coordinates": pos, "Velocities": vel,
                               "ParticleIDs": np.arange(1, n3 + 1, dtype=np.uint64),
                               "Masses": np.full(n3, m_dm)}}
    if gas:
        gpos, gvel = displace(lattice(n, L, 1.0) % L, f.psi1_gas, f.grad_phi2_gas)
        u = internal_energy_from_temperature(initial_gas_temperature(cosmo, z_start))
        particles["PartType0"] = {"Coordinates": gpos, "Velocities": gvel,
                                  "ParticleIDs": np.arange(n3 + 1, 2 * n3 + 1, dtype=np.uint64),
                                  "Masses": np.full(n3, m_gas), "InternalEnergy": np.full(n3, u)}
    counts = np.zeros(6, dtype=np.int64)
    counts[1] = n3
    counts[0] = n3 if gas else 0
    mass_table = np.zeros(6)
    mass_table[1], mass_table[0] = m_dm, m_gas
    header = {"BoxSize": L, "Time": a, "Redshift": z_start, "Omega0": cosmo.Omega_m,
              "OmegaLambda": cosmo.Omega_L, "OmegaBaryon": cosmo.Omega_b if gas else 0.0,
              "HubbleParam": cosmo.h, "MassTable": mass_table, "NumPart_ThisFile": counts,
              "NumPart_Total": (counts & 0xFFFFFFFF).astype(np.uint32),
              "NumPart_Total_HighWord": (counts >> 32).astype(np.uint32), "NumFilesPerSnapshot": 1,
              "Flag_Sfr": 0, "Flag_Cooling": 0, "Flag_Feedback": 0, "Flag_StellarAge": 0,
              "Flag_Metals": 0, "Flag_DoublePrecision": 1, "Flag_Entropy_ICs": 0,
              "pesph_ic_generator": "2lpt" if not zeldovich else "zeldovich",
              "pesph_ic_seed": seed, "pesph_power_model": plin.model,
              "pesph_velocity_convention": "Velocities = v_pec / sqrt(a) (GADGET); w = a^2 dx/dt = a^1.5 u",
              "pesph_sigma_8": cosmo.sigma_8, "pesph_n_s": cosmo.n_s}
    if return_fields:
        return particles, header, f
    return particles, header
