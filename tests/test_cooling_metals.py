"""Metal-line cooling: SD93 / W09 CIE, CLOUDY photoionised (HM12), and the Wiersma09 reader."""

import h5py
import numpy as np
import pytest

from pesph.cooling import CoolingConfig, CoolingModel, CoolingTableError
from pesph.cooling.data_paths import shipped
from pesph.cooling.metals import (CloudyPhotoionised, SD93CIE, Wiersma09CIE, Wiersma09Elements,
                                  REST_ELEMENTS, TRACKED_ELEMENTS)

Z_SUN = 0.0129


@pytest.fixture(scope="module")
def models():
    return {
        "cie": CoolingModel(CoolingConfig(uvb="hm12", metals="cie", cie_table="wiersma09")),
        "photo": CoolingModel(CoolingConfig(uvb="hm12", metals="photoionised")),
    }


def _metal_net(m, nH, T, z, Z):
    r = m.rates(nH, T, z, Z=Z)
    return (r.cooling["metals"] - r.heating["metals"]) / nH ** 2


def test_photoionised_suppressed_relative_to_cie(models):
    """W09 / Huang+19 App. C: photoionisation over-ionises the coolants in warm diffuse gas.

    Both curves are CLOUDY calculations (W09 z_collis CIE vs grackle's HM12 table), solar
    metallicity. Pointwise the photoionised net metal cooling must be lower for
    1e4 < T < 1e5 K and 1e-5 < n_H < 1e-4 cm^-3, and on average by more than 0.3 dex."""
    T = np.logspace(4.0, 5.0, 21)
    logs = []
    for nH in (1e-5, 3e-5, 1e-4):
        for z in (0.0, 1.0):
            cie = _metal_net(models["cie"], nH, T, z, Z_SUN)
            ph = _metal_net(models["photo"], nH, T, z, Z_SUN)
            assert np.all(ph < cie), (nH, z)
            logs.append(np.log10(cie / np.maximum(ph, 1e-30)))
    assert np.mean(logs) > 0.3


def test_metal_rates_scale_linearly_with_Z(models):
    for m in models.values():
        a = _metal_net(m, 1e-3, 2e5, 1.0, 0.1 * Z_SUN)
        b = _metal_net(m, 1e-3, 2e5, 1.0, Z_SUN)
        assert b == pytest.approx(10 * a, rel=1e-10)


def test_sd93_metal_peak():
    """SD93 solar CIE metal cooling peaks near 10^5.3 K at ~1e-21 erg cm^3 s^-1 (SD93 Fig. 18)."""
    s = SD93CIE()
    logT = np.linspace(4.5, 6.5, 201)
    L = s.per_nH2(1.0, 10 ** logT, 1.2, 0.0, False)[0]
    k = np.argmax(L)
    assert 5.0 < logT[k] < 5.5
    assert 5e-22 < L[k] < 3e-21
    assert s.per_nH2(1.0, 5e3, 1.0, 0.0, False)[0] == 0.0  # no SD93 data below 1e4 K


def test_cloudy_table_nan_masked_and_edges():
    c = CloudyPhotoionised()
    assert np.all(np.isfinite(c.logH)) and np.all(np.isfinite(c.logC))
    # clamping beyond the table edges (n_H > 1e4, z > 14.85) gives the edge values
    a = c.per_nH2(1e4, 1e5, 1.0, 14.849, True)
    b = c.per_nH2(1e6, 1e5, 1.0, 20.0, True)
    assert a == pytest.approx(b)
    # without a background the no-UVB CLOUDY table is used (pure cooling)
    assert c.per_nH2(1e-5, 3e4, 1.0, 0.0, False)[0] > c.per_nH2(1e-5, 3e4, 1.0, 0.0, True)[0]


def test_malformed_sd93_and_hdf5_rejected(tmp_path):
    (tmp_path / "m-00.cie").write_text("title\n\nlog(T) ne\n4.0 1 2 3\n4.1 1 2 3\n")
    (tmp_path / "mzero.cie").write_text("title\n")
    with pytest.raises(CoolingTableError, match="expected 12 columns"):
        SD93CIE(tmp_path)
    bad = tmp_path / "z_collis.hdf5"
    bad.write_text("not hdf5")
    with pytest.raises(CoolingTableError, match="not a readable HDF5"):
        Wiersma09CIE(path=bad)
    with h5py.File(tmp_path / "empty.h5", "w") as f:
        f.create_group("CoolingRates")
    with pytest.raises(CoolingTableError, match="missing dataset"):
        CloudyPhotoionised(path=tmp_path / "empty.h5")


# ------------------------------------------------------------------------ synthetic Wiersma09
LOGT = np.linspace(2.0, 9.0, 36)
NH = np.logspace(-8, 0, 9)
HE = np.array([0.238, 0.298])
EL_CONST = {el: (k + 1) * 1e-24 for k, el in enumerate(TRACKED_ELEMENTS + REST_ELEMENTS)}


def _write_w09(path, z, transpose=False, drop=None):
    with h5py.File(shipped("z_collis.hdf5"), "r") as src:
        names = src["Header/Abundances/Abund_names"][()]
        mf = src["Header/Abundances/Solar_mass_fractions"][()]
    with h5py.File(path, "w") as f:
        f["Header/Redshift"] = np.array([z])
        f["Header/Abundances/Abund_names"] = names
        f["Header/Abundances/Solar_mass_fractions"] = mf
        for el, cst in EL_CONST.items():
            # cooling rising with T and falling with n_H, times (1+z), so interpolation is visible
            L = cst * (1 + z) * (LOGT[:, None] / 5.0) * (1 - 0.01 * np.log10(NH)[None, :])
            f[f"{el}/Net_Cooling"] = L.T if transpose else L
            f[f"{el}/Temperature_bins"] = 10 ** LOGT
            f[f"{el}/Hydrogen_density_bins"] = NH
        ne_sun = np.full((len(LOGT), len(NH)), 1.2)
        f["Solar/Electron_density_over_n_h"] = ne_sun.T if transpose else ne_sun
        ne_free = np.stack([np.full((len(LOGT), len(NH)), 1.1), np.full((len(LOGT), len(NH)),
                                                                         1.2)])
        f["Metal_free/Electron_density_over_n_h"] = (np.swapaxes(ne_free, 1, 2) if transpose
                                                     else ne_free)
        f["Metal_free/Helium_mass_fraction_bins"] = HE
        if drop:
            del f[drop]


@pytest.fixture
def w09dir(tmp_path):
    _write_w09(tmp_path / "z_0.000.hdf5", 0.0)
    _write_w09(tmp_path / "z_1.000.hdf5", 1.0)
    _write_w09(tmp_path / "z_collis.hdf5", 0.0, drop="Header/Redshift")  # must be ignored
    return tmp_path


def _expected(el, logT, nH, z):
    return EL_CONST[el] * (1 + z) * (logT / 5.0) * (1 - 0.01 * np.log10(nH))


def test_wiersma09_reader_element_by_element(w09dir):
    Y = 0.24
    w = Wiersma09Elements(w09dir, Y=Y)
    np.testing.assert_allclose(w.z_nodes, [0.0, 1.0])
    ratio = (1.1 + (Y - 0.238) / 0.06 * 0.1) / 1.2       # W09 eq. 3 electron factor
    logT, nH, z = 5.1, 10 ** -3.5, 0.5
    got = w.per_nH2(nH, 10 ** logT, 1.0, z, True)
    for k, el in enumerate(TRACKED_ELEMENTS):
        assert got[k] == pytest.approx(_expected(el, logT, nH, z) * ratio, rel=1e-9), el
    rest = sum(_expected(el, logT, nH, z) for el in REST_ELEMENTS) * ratio
    assert got[-1] == pytest.approx(rest, rel=1e-9)

    # factors: doubling carbon doubles only the carbon channel; solar pattern -> Z / Z_sun
    X_H = 1 - Y
    sol = {s: w.X_sun[k] for k, s in enumerate(("C", "O", "Si", "Fe"))}
    f1 = w.factors(np.array([w.Z_sun]), sol, X_H)
    f2 = w.factors(np.array([w.Z_sun + sol["C"]]), dict(sol, C=2 * sol["C"]), X_H)
    h = w.X_H_sun / X_H
    np.testing.assert_allclose(f1[:, 0], h, rtol=1e-6)
    np.testing.assert_allclose(f2[:, 0] / f1[:, 0], [2, 1, 1, 1, 1], rtol=1e-6)
    np.testing.assert_allclose(w.factors(np.array([0.5 * w.Z_sun]), None, X_H)[:, 0], 0.5 * h,
                               rtol=1e-6)


def test_wiersma09_model_and_transposed_layout(tmp_path, w09dir):
    m = CoolingModel(CoolingConfig(uvb="hm12", metals="wiersma09", wiersma09_path=str(w09dir)))
    ab = {"C": 0.002, "O": 0.005, "Si": 0.0007, "Fe": 0.001}
    r = m.rates(1e-3, 1e5, 0.5, Z=0.0129, abundances=ab)
    assert r.cooling["metals"] > 0
    tdir = tmp_path / "t"
    tdir.mkdir()
    _write_w09(tdir / "z_0.000.hdf5", 0.0, transpose=True)
    a = Wiersma09Elements(tdir).per_nH2(1e-3, 1e5, 1.0, 0.0, True)
    b = Wiersma09Elements(w09dir).per_nH2(1e-3, 1e5, 1.0, 0.0, True)
    np.testing.assert_allclose(a, b)


@pytest.mark.parametrize("drop, match", [
    ("Carbon/Net_Cooling", "missing dataset/group 'Carbon/Net_Cooling'"),
    ("Solar/Electron_density_over_n_h", "Solar/Electron_density_over_n_h"),
    ("Header/Redshift", "Header/Redshift"),
])
def test_wiersma09_malformed(tmp_path, drop, match):
    _write_w09(tmp_path / "z_0.000.hdf5", 0.0, drop=drop)
    with pytest.raises(CoolingTableError, match=match):
        Wiersma09Elements(tmp_path)


def test_wiersma09_wrong_shape_and_empty_dir(tmp_path):
    with pytest.raises(CoolingTableError, match="no z_"):
        Wiersma09Elements(tmp_path)
    p = tmp_path / "z_0.000.hdf5"
    _write_w09(p, 0.0)
    with h5py.File(p, "a") as f:
        del f["Oxygen/Net_Cooling"]
        f["Oxygen/Net_Cooling"] = np.zeros((3, 4))
    with pytest.raises(CoolingTableError, match="Oxygen/Net_Cooling has shape"):
        Wiersma09Elements(tmp_path)
