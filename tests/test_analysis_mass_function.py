"""Tests of the halo mass function tools."""

import math

import numpy as np
import pytest

from pesph.analysis.mass_function import (DELTA_C, compare_with_models, measured_mass_function,
                                          sheth_tormen, sheth_tormen_multiplicity)
from pesph.cosmology.background import Cosmology
from pesph.cosmology.power import LinearPower


def test_measured_mass_function_counts_and_errors():
    rng = np.random.default_rng(0)
    m = 10 ** rng.uniform(11, 14, 1000)
    res = measured_mass_function(m, 100.0, n_bins=6, m_min=1e11, m_max=1e14)
    assert res["count"].sum() == 1000
    assert np.allclose(res["dn_dlog10m"], res["count"] / (1e6 * 0.5))
    assert np.allclose(res["error"], np.sqrt(res["count"]) / (1e6 * 0.5))
    assert np.allclose(res["dn_dlog10m"], 1000 / 3 / 1e6, rtol=0.3)


def test_sheth_tormen_multiplicity_is_normalised():
    # ST99: A = 0.3222 makes int f(sigma) dln(1/sigma) = 1, i.e. all mass ends up in halos.
    from scipy import integrate

    val = integrate.quad(lambda lnnu: sheth_tormen_multiplicity(DELTA_C / math.exp(lnnu)),
                         -30, 5, limit=400)[0]
    assert val == pytest.approx(1.0, rel=2e-3)


def test_sheth_tormen_against_colossus():
    pytest.importorskip("colossus")
    from colossus.cosmology import cosmology as cc
    from colossus.lss import mass_function as cmf

    cosmo = Cosmology()
    M = np.logspace(10, 15, 11)
    ours = sheth_tormen(M, 0.0, cosmo, LinearPower(cosmo, "eh98"))
    cc.setCosmology("pesph-mf", {"flat": True, "H0": 70.0, "Om0": 0.3, "Ob0": 0.045, "sigma8": 0.8,
                                 "ns": 0.96, "relspecies": False, "Tcmb0": 2.7255})
    ref = math.log(10) * cmf.massFunction(M, 0.0, mdef="fof", model="sheth99", q_out="dndlnM",
                                          deltac_args={"corrections": False})
    # limited by colossus's interpolated sigma(R) (~4e-4, amplified by exp(-a nu^2/2) at 1e15)
    assert np.allclose(ours, ref, rtol=0.01)
    assert DELTA_C == pytest.approx(1.68647, rel=1e-5)


def test_compare_with_models_returns_all():
    res = measured_mass_function(10 ** np.array([12.0, 12.5, 13.0]), 50.0, n_bins=2)
    mods = compare_with_models(res, 0.0)
    assert "sheth_tormen" in mods
    for v in mods.values():
        assert v.shape == (2,) and np.all(v > 0)
