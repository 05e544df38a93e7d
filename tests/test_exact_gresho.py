"""Gresho-Chan vortex profiles (validation.md)."""

import numpy as np
import pytest

from pesph.exact.gresho import gresho_equilibrium_residual, gresho_pressure, gresho_vphi


def test_values_and_continuity():
    v = gresho_vphi(np.array([0.1, 0.2, 0.3, 0.4, 0.5]))
    assert v == pytest.approx([0.5, 1.0, 0.5, 0.0, 0.0])
    for r0 in (0.2, 0.4):
        lo, hi = gresho_pressure(np.array([r0 - 1e-12, r0 + 1e-12]))
        assert lo == pytest.approx(hi, abs=1e-9)
    assert gresho_pressure(np.array([0.0]))[0] == 5.0
    assert gresho_pressure(np.array([1.0]))[0] == pytest.approx(3 + 4 * np.log(2))


def test_radial_equilibrium():
    r = np.concatenate([np.linspace(0.01, 0.19, 40), np.linspace(0.21, 0.39, 40),
                        np.linspace(0.41, 0.8, 20)])
    assert np.max(np.abs(gresho_equilibrium_residual(r))) < 1e-6
    # A wrong pressure (no log term) is not in equilibrium: the residual test has teeth.
    dr = 1e-6
    wrong = lambda x: 9 + 12.5 * x**2 - 20 * x  # noqa: E731
    res = (wrong(0.3 + dr) - wrong(0.3 - dr)) / (2 * dr) - gresho_vphi(0.3) ** 2 / 0.3
    assert abs(res) > 1.0
