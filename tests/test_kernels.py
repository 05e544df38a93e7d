"""Kernel normalisation, compact support and derivatives (all kernels of the engine)."""

import numpy as np
import pytest
from scipy.integrate import quad

from pesph import _engine

KERNELS = ["cubic", "quintic", "wendland-c2", "wendland-c4"]


@pytest.mark.parametrize("name", KERNELS)
def test_normalised_in_3d(name):
    # int_0^1 4 pi q^2 W(q) dq = 1 for unit support.
    val, _ = quad(lambda q: 4 * np.pi * q * q * _engine.kernel_w(name, [q])[0], 0, 1, limit=200)
    assert val == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("name", KERNELS)
def test_compact_support_and_smooth_edge(name):
    q = np.array([1.0, 1.0 + 1e-9, 2.0])
    assert np.all(_engine.kernel_w(name, q) == 0.0)
    assert np.all(_engine.kernel_dw(name, q) == 0.0)
    # Value and slope go to zero continuously at the edge.
    assert abs(_engine.kernel_w(name, [1 - 1e-6])[0]) < 1e-12
    assert abs(_engine.kernel_dw(name, [1 - 1e-6])[0]) < 1e-8


@pytest.mark.parametrize("name", KERNELS)
def test_derivative_matches_finite_difference(name):
    q = np.linspace(0.01, 0.99, 197)
    eps = 1e-6
    fd = (_engine.kernel_w(name, q + eps) - _engine.kernel_w(name, q - eps)) / (2 * eps)
    np.testing.assert_allclose(_engine.kernel_dw(name, q), fd, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("name", KERNELS)
def test_monotonic_positive(name):
    q = np.linspace(0, 0.999, 500)
    w = _engine.kernel_w(name, q)
    assert np.all(w > 0)
    assert np.all(np.diff(w) <= 1e-14)


def test_unknown_kernel_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown kernel 'gauss'"):
        _engine.kernel_w("gauss", [0.5])
