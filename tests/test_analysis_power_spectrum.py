"""Tests of the particle power spectrum estimator."""

import math

import numpy as np
import pytest

from pesph.analysis.power_spectrum import power_spectrum, power_spectrum_mesh
from pesph.cosmology.ics import gaussian_random_field_k

L = 100.0


def test_poisson_shot_noise_is_subtracted():
    rng = np.random.default_rng(0)
    n_p = 20000
    res = power_spectrum(rng.random((n_p, 3)) * L, 1.0, L, n_mesh=32, n_bins=8)
    assert res["shot_noise"] == pytest.approx(L**3 / n_p)
    ok = res["n_modes"] > 0
    # residual power of a Poisson sample after subtraction: consistent with 0 within its scatter
    # (each bin mean of |delta|^2 ~ P_shot has fractional error sqrt(2/n_modes))
    sigma = res["shot_noise"] * np.sqrt(2.0 / res["n_modes"][ok]) / 0.6  # deconvolution boosts it
    assert np.all(np.abs(res["power"][ok]) < 4 * sigma)
    assert abs(np.mean(res["power"][ok])) < 0.05 * res["shot_noise"]
    raw = power_spectrum(rng.random((n_p, 3)) * L, 1.0, L, n_mesh=32, n_bins=8, subtract_shot_noise=False)
    assert np.mean(raw["power"][ok]) > 0.9 * res["shot_noise"]


def test_unequal_masses_shot_noise():
    rng = np.random.default_rng(1)
    m = rng.uniform(0.1, 2.0, 30000)
    res = power_spectrum(rng.random((30000, 3)) * L, m, L, n_mesh=32, n_bins=6)
    assert res["shot_noise"] == pytest.approx(L**3 * np.sum(m**2) / np.sum(m) ** 2)
    ok = res["n_modes"] > 0
    assert abs(np.mean(res["power"][ok])) < 0.05 * res["shot_noise"]


def _poisson_sample(delta, n_per_cell, rng):
    """Poisson-sample a positive density 1 + delta (cell-centred, uniform inside each cell)."""
    n = delta.shape[0]
    counts = rng.poisson(n_per_cell * (1.0 + delta)).ravel()
    cells = np.repeat(np.arange(n**3), counts)
    ijk = np.stack(np.unravel_index(cells, (n, n, n)), axis=1)
    return (ijk + rng.random(ijk.shape)) * (L / n)


def test_recovers_input_power_of_a_gaussian_field():
    # Draw a weak Gaussian field on a 64^3 grid, Poisson-sample it with particles, and measure
    # with a 32^3 CIC mesh: after deconvolution and shot-noise subtraction the result must match
    # the realised field's power at k < k_Nyquist(32)/2 (same modes, so cosmic variance cancels).
    n = 64
    kf = 2 * math.pi / L
    power = lambda k: 0.02 * (L / (2 * math.pi)) ** 3 * (k / kf) ** -1.5 * np.exp(-(k / (8 * kf)) ** 2)  # noqa: E731
    dk = gaussian_random_field_k(n, L, power, seed=3)
    delta = np.fft.irfftn(dk, s=(n, n, n), axes=(0, 1, 2))
    assert delta.min() > -1
    rng = np.random.default_rng(4)
    pos = _poisson_sample(delta, 4.0, rng)
    kmax = math.pi * 32 / L / 2
    res = power_spectrum(pos, 1.0, L, n_mesh=32, n_bins=6, k_max=kmax)
    ref = power_spectrum_mesh(delta, L, n_bins=6, k_max=kmax)
    ok = res["n_modes"] > 0
    # The residual is the Poisson noise of the sample: signal x noise cross term and noise power,
    # fractional scatter ~ sqrt(2/N_modes) (2 sqrt(s) + s), s = P_shot / P.
    s = res["shot_noise"] / ref["power"][ok]
    err = np.sqrt(2.0 / res["n_modes"][ok]) * (2 * np.sqrt(s) + s)
    assert np.all(np.abs(res["power"][ok] / ref["power"][ok] - 1) < 4 * err)
    # measured: within 2 % in the three highest bins; without the CIC deconvolution 16-29 % low
    raw = power_spectrum(pos, 1.0, L, n_mesh=32, n_bins=6, k_max=kmax, deconvolve=False)
    assert raw["power"][-1] / ref["power"][-1] < 0.85
