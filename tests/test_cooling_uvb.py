"""TREECOOL readers, UVB interpolation, reionisation behaviour and malformed tables."""

import numpy as np
import pytest

from pesph.cooling import CoolingTableError, UVBackground
from pesph.cooling.errors import CoolingConfigError
from pesph.cooling.uvb import read_treecool


def test_hm12_z0_row():
    # data README §1.1: Gamma_HI(z=0) = 2.27e-14 s^-1, heating 1.43e-25 erg s^-1 (ChaNGa copy)
    r = UVBackground("hm12").rates(0.0)
    assert r.gamma_HI == pytest.approx(2.28e-14, rel=0.01)
    assert r.eps_HI == pytest.approx(1.424e-25, rel=0.01)


def test_hm01_derived_matches_published_gamma_hi():
    """Our HM01-derived table vs Rahmati et al. 2013 Table 2 (HM01 Gamma_HI, z = 0-5).

    The data README reports agreement within 0.5 % at the HM01 redshifts; here we interpolate in
    log(1+z) between rows, so we allow 3 %."""
    ref = {0: 8.34e-14, 1: 7.39e-13, 2: 1.50e-12, 3: 1.16e-12, 4: 7.92e-13, 5: 5.43e-13}
    uvb = UVBackground("hm01")
    for z, g in ref.items():
        assert uvb.rates(z).gamma_HI == pytest.approx(g, rel=0.03), z


def test_above_zmax_behaviour_and_reionisation_redshift():
    on = UVBackground("hm12", above_zmax="constant")
    off = UVBackground("hm12")
    zmax = off.z_max
    assert zmax == pytest.approx(15.1, abs=0.05)
    assert off.rates(zmax + 1).is_zero
    assert on.rates(zmax + 1).gamma_HI == pytest.approx(on.rates(zmax).gamma_HI)
    r = UVBackground("hm12", reionisation_redshift=8.0)
    assert r.rates(8.5).is_zero and not r.rates(7.5).is_zero
    # FG09 Dec-2011 goes to zero in its last row (z ~ 10.7): interpolation is linear there
    fg = UVBackground("fg09")
    assert 0 < fg.rates(10.65).gamma_HI < fg.rates(10.5).gamma_HI
    assert UVBackground("none").rates(3.0).is_zero


def test_interpolation_is_log_linear_between_rows():
    uvb = UVBackground("hm12")
    x = uvb.table[:, 0]
    xm = 0.5 * (x[10] + x[11])
    zm = 10 ** xm - 1
    expect = np.sqrt(uvb.table[10, 1] * uvb.table[11, 1])
    assert uvb.rates(zm).gamma_HI == pytest.approx(expect, rel=1e-10)


def test_unknown_background_names_key():
    with pytest.raises(CoolingConfigError, match="uvb"):
        UVBackground("hm96")


@pytest.mark.parametrize("text, match", [
    ("0.0 1 2 3 4 5\n0.1 1 2 3 4 5 6\n", "expected 7 columns"),
    ("0.0 1 2 3 4 5 x\n0.1 1 2 3 4 5 6\n", "non-numeric"),
    ("0.1 1 2 3 4 5 6\n0.0 1 2 3 4 5 6\n", "not strictly increasing"),
    ("0.0 1 2 3 4 5 6\n0.1 1 -2 3 4 5 6\n", "negative"),
    ("0.0 1 2 3 4 5 6\n", "fewer than 2"),
    ("0.0 1 2 3 4 5 6\n0.1 1 2 3 4 5 nan\n", "non-finite"),
])
def test_malformed_treecool_rejected(tmp_path, text, match):
    p = tmp_path / "TREECOOL_bad"
    p.write_text(text)
    with pytest.raises(CoolingTableError, match=match) as exc:
        read_treecool(p)
    assert str(p) in str(exc.value) and "\n" not in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_missing_table(tmp_path):
    with pytest.raises(CoolingTableError, match="not found"):
        UVBackground("hm12", tables_path=tmp_path)


def test_header_and_blank_lines_allowed(tmp_path):
    p = tmp_path / "TREECOOL_ok"
    p.write_text("## header\n\n0.0 1e-13 1e-13 1e-15 1e-24 1e-24 1e-25\n"
                 "0.5 2e-13 2e-13 2e-15 2e-24 2e-24 2e-25\n\n")
    uvb = UVBackground(path=p)
    assert uvb.rates(0.0).gamma_HI == pytest.approx(1e-13)
