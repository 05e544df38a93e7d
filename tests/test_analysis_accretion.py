"""Accretion modes from consecutive outputs (Huang et al. 2019 §5.3) on a constructed history,
and the ``pesph analyse`` / ``pesph figures`` commands end to end on the same synthetic run."""

import json

import numpy as np
import pytest

from analysis_helpers import OM, OL, nfw_sample, rho_crit, write_cosmo_snapshot
from pesph.analysis.accretion import T_CUT_H19, classify_accretion
from pesph.analysis.galaxies import find_galaxies
from pesph.analysis.haloes import bryan_norman_delta, find_haloes
from pesph.analysis.snapshot_data import load_snapshot
from pesph.cli import main

A_OUT = (0.45, 0.5, 0.55)
RHO_ISM = 0.5 * 1.6726e-24 / 0.76 / 6.7679e-32     # n_H = 0.5 cm^-3 in Msun / kpc^3


def _plummer(n, b, rng):
    r = np.minimum(b / np.sqrt(rng.random(n) ** (-2 / 3) - 1), 8 * b)
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None] * r[:, None]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """Three outputs of one galaxy in an NFW halo; gas IDs 1..: core (always in), A (cloud
    outside, then accreted: 30 hot T_max, 30 cold), C (in, out with a wind, back in),
    D (in, out, back in without a wind)."""
    d = tmp_path_factory.mktemp("accr")
    return d, _write_history(d)


@pytest.fixture(scope="module")
def run_dir_on_the_fly(tmp_path_factory):
    """The same history with the tracking module's accretion fields (see
    test_on_the_fly_modes_of_a_constructed_history)."""
    d = tmp_path_factory.mktemp("accr_otf")
    return d, _write_history(d, on_the_fly=True)


def _write_history(d, on_the_fly=False):
    rng = np.random.default_rng(7)
    a0 = A_OUT[1]
    m_h = 1e12
    r_vir = (3 * m_h / (4 * np.pi * bryan_norman_delta(OM / a0**3 / (OM / a0**3 + OL)) * rho_crit(a0))) ** (1 / 3)
    box = 6 * r_vir / a0
    c = np.full(3, 0.5 * box)
    off, mp = nfw_sample(3000, m_h, r_vir, 10.0, 2.0, rng)
    n_bg = int(OM * rho_crit(1.0) / a0**3 * (box * a0) ** 3 / mp)
    dm = {"pos": np.vstack([np.mod(c + off / a0, box), rng.random((n_bg, 3)) * box]),
          "mass": np.full(3000 + n_bg, mp), "ids": np.arange(100000, 100000 + 3000 + n_bg)}
    n_core, n_a, n_c, n_d = 300, 60, 20, 20
    inside = {k: _plummer(n, 3.0, rng) / a0 for k, n in (("core", n_core), ("A", n_a), ("C", n_c), ("D", n_d))}
    far = c + np.array([0.3 * r_vir / a0, 0, 0])           # a diffuse cloud outside the galaxy
    outside = {k: far + rng.normal(scale=5.0, size=(len(v), 3)) for k, v in inside.items()}
    tmax_a = np.r_[np.full(30, 1e6), np.full(30, 1e4)]
    stars = {"pos": np.mod(c + _plummer(600, 3.0, rng) / a0, box), "mass": np.full(600, 1e7),
             "ids": np.arange(50000, 50600)}
    where = [{"A": "out", "C": "in", "D": "in"}, {"A": "in", "C": "out", "D": "out"},
             {"A": "in", "C": "in", "D": "in"}]
    for k, (a, w) in enumerate(zip(A_OUT, where)):
        groups = [c + inside[g] if w[g] == "in" else outside[g] for g in ("A", "C", "D")]
        pos = np.mod(np.vstack([c + inside["core"]] + groups), box)
        n = len(pos)
        ism = np.concatenate([np.ones(n_core, bool)] + [np.full(len(inside[g]), w[g] == "in")
                                                        for g in ("A", "C", "D")])
        tmax = np.r_[np.full(n_core, 2e4), tmax_a, np.full(n_c, 1e4), np.full(n_d, 1e4)]
        wind = np.r_[np.zeros(n_core + n_a), np.full(n_c, 0.47 if k >= 1 else 0.0), np.zeros(n_d)]
        gas = {"pos": pos, "mass": np.full(n, 2e7), "ids": np.arange(1, n + 1),
               "rho": np.where(ism, RHO_ISM, RHO_ISM / 1e3), "T": np.where(ism, 1e4, 2e5),
               "sfr": np.where(ism, 0.01, 0.0),
               "extra": {"MaximumTemperature": tmax, "WindLaunchTime": wind,
                         "Metallicity": np.where(ism, 0.02, 0.001)}}
        if on_the_fly:
            gas["extra"].update(_on_the_fly_fields(k, n_core, n_a, n_c, n_d))
            # MaximumTemperature is never reset: every A particle was once hot; the event's
            # T_max (AccretionMaximumTemperature) keeps 30 of them cold
            gas["extra"]["MaximumTemperature"][n_core:n_core + n_a] = 1e6
            st = {"AccretionTime": np.full(600, -1.0), "AccretionCount": np.zeros(600),
                  "AccretionMaximumTemperature": np.zeros(600), "WindLaunchTime": np.full(600, -1.0),
                  "InitialMass": np.full(600, 1e7 / 1e10)}     # code mass
            if k >= 1:   # ten stars formed from gas accreted at a = 0.49 (T_max 1e4 K)
                st["AccretionTime"][:10], st["AccretionCount"][:10] = 0.49, 1
                st["AccretionMaximumTemperature"][:10] = 1e4
                st["InitialMass"][:10] = 2e7 / 1e10
            stars = {**stars, "extra": st}
        write_cosmo_snapshot(d / f"snapshot_{k:04d}.hdf5", a, box, gas=gas, dm=dm, stars=stars)
    return n_core, n_a, n_c, n_d


def _on_the_fly_fields(k, n_core, n_a, n_c, n_d):
    """Output k of the tracking module's accretion fields: A accreted at a = 0.48 (30 with
    T_max 1e6 K, 30 with 1e4 K), C (a member at the first find) back at 0.52 after its wind at
    0.47, D (accreted once at 0.44) back at 0.53 without a wind, five of them twice within the
    second interval."""
    n = n_core + n_a + n_c + n_d
    at, count, atmax = np.full(n, -1.0), np.zeros(n), np.zeros(n)
    a_, c_, d_ = slice(n_core, n_core + n_a), slice(n_core + n_a, n - n_d), slice(n - n_d, n)
    at[d_], count[d_], atmax[d_] = 0.44, 1, 2e4
    if k >= 1:
        at[a_], count[a_] = 0.48, 1
        atmax[a_] = np.r_[np.full(30, 1e6), np.full(30, 1e4)]
    if k >= 2:
        at[c_], count[c_], atmax[c_] = 0.52, 1, 3e5
        at[d_], count[d_], atmax[d_] = 0.53, 2, 1e4
        count[n - n_d:n - n_d + 5] = 3
    return {"AccretionTime": at, "AccretionCount": count, "AccretionMaximumTemperature": atmax}


def test_modes_of_a_constructed_history(run_dir):
    d, (n_core, n_a, n_c, n_d) = run_dir
    seq = []
    for k in range(3):
        snap = load_snapshot(d / f"snapshot_{k:04d}.hdf5")
        haloes = find_haloes(snap, min_members=100)
        gals = find_galaxies(snap, tau=4.0, haloes=haloes)
        assert len(gals) == 1 and gals["Resolved"][0] == 1
        seq.append((snap, gals, haloes))
    res = classify_accretion(seq, T_CUT_H19)
    assert len(res) == 2
    m = 2e7
    # first interval: cloud A, pristine, 30 hot and 30 cold
    assert res[0]["mass"] == pytest.approx({"cold": 30 * m, "hot": 30 * m, "wind": 0.0, "other": 0.0})
    # second: C and D come back, C after a wind launch
    assert res[1]["mass"] == pytest.approx({"cold": 0.0, "hot": 0.0, "wind": n_c * m, "other": n_d * m})
    assert res[0]["dt_gyr"] > 0.3
    assert res[0]["rate"]["hot"] == pytest.approx(30 * m / (res[0]["dt_gyr"] * 1e9))
    assert res[1]["per_galaxy"].sum() == pytest.approx((n_c + n_d) * m)
    # a snapshot without T_max is named
    with pytest.raises(Exception, match="MaximumTemperature"):
        s, g, h = seq[1]
        del s.gas.extra["tmax"]
        classify_accretion([seq[0], (s, g, h)])


def _sequence(d):
    seq = []
    for k in range(3):
        snap = load_snapshot(d / f"snapshot_{k:04d}.hdf5")
        haloes = find_haloes(snap, min_members=100)
        gals = find_galaxies(snap, tau=4.0, haloes=haloes)
        seq.append((snap, gals, haloes))
    return seq


def test_on_the_fly_modes_of_a_constructed_history(run_dir_on_the_fly, tmp_path):
    """The engine's accretion fields classify by the event's T_max (not the never-reset
    MaximumTemperature), count stars at their initial mass, take wind mode from a launch before
    the accretion, give the rates at each find and count the events an interval hides."""
    d, (n_core, n_a, n_c, n_d) = run_dir_on_the_fly
    seq = _sequence(d)
    res = classify_accretion(seq, T_CUT_H19)
    m = 2e7
    assert [r["method"] for r in res] == ["on-the-fly", "on-the-fly"]
    # A: 30 hot, 30 cold by AccretionMaximumTemperature (MaximumTemperature says all hot); ten
    # stars formed from gas accreted cold, at their initial mass
    assert res[0]["mass"] == pytest.approx({"cold": 40 * m, "hot": 30 * m, "wind": 0.0, "other": 0.0})
    assert res[0]["events"] == 70 and res[0]["repeat_events"] == 0
    # C back after its wind (though a first accretion, T_max 3e5 K), D re-accreted without one
    assert res[1]["mass"] == pytest.approx({"cold": 0.0, "hot": 0.0, "wind": n_c * m, "other": n_d * m})
    assert res[1]["events"] == n_c + n_d and res[1]["repeat_events"] == 5
    assert res[1]["per_galaxy"].sum() == pytest.approx((n_c + n_d) * m)
    finds = res[1]["finds"]
    assert finds["a"] == pytest.approx([0.52, 0.53])
    assert finds["mass"]["wind"] == pytest.approx([n_c * m, 0.0])
    assert finds["mass"]["other"] == pytest.approx([0.0, n_d * m])
    # the first find of the second interval spans the time since the last find of the first
    from pesph.analysis.accretion import cosmic_time_gyr

    t = cosmic_time_gyr(seq[0][0], np.array([0.49, 0.52, 0.53]))
    assert finds["dt_gyr"] == pytest.approx(np.diff(t), rel=1e-9)
    assert finds["rate"]["wind"][0] == pytest.approx(n_c * m / (np.diff(t)[0] * 1e9))
    # the snapshot method is still there on request, and says so
    old = classify_accretion(seq, T_CUT_H19, method="snapshots")
    assert [r["method"] for r in old] == ["snapshots", "snapshots"]
    assert old[0]["mass"]["hot"] == pytest.approx(60 * m)        # MaximumTemperature, never reset
    # the figure uses the on-the-fly method and says so
    _figures(d, tmp_path, ("accretion",))
    data = json.loads((tmp_path / "accretion" / "accretion.json").read_text())
    run = data["data"][next(iter(data["data"]))]
    assert run["method"] == "on-the-fly" and run["intervals"][1]["finds"]["a"] == pytest.approx([0.52, 0.53])
    # a snapshot without the fields is named
    s, g, h = seq[1]
    del s.gas.extra["accretion_tmax"]
    with pytest.raises(Exception, match="AccretionMaximumTemperature"):
        classify_accretion([seq[0], (s, g, h)], method="on-the-fly")


def test_analyse_and_figures_commands(run_dir, tmp_path, capsys):
    d, _ = run_dir
    snap = d / "snapshot_0002.hdf5"
    out = tmp_path / "cat.hdf5"
    assert main(["analyse", "galaxies", str(snap), "--output", str(out), "--tau", "4"]) == 0
    assert "1 galaxies" in capsys.readouterr().out
    from pesph.analysis.catalogue import galaxy_members, read_catalogue

    cat = read_catalogue(out)
    assert cat["Galaxies"]["attrs"]["count"] == 1 and len(cat["Haloes"]["MVir"]) == 1
    assert len(galaxy_members(cat, "Gas")[0]) == 400 and len(galaxy_members(cat, "Star")[0]) == 600
    assert main(["analyse", "galaxies", str(snap), "--output", str(out)]) == 2      # exists
    assert "exists" in capsys.readouterr().err
    assert main(["analyse", "haloes", str(snap), "--output", str(tmp_path / "h.hdf5")]) == 0
    _figures(d, tmp_path, ("phases", "accretion"))
    assert main(["figures", "phases", str(tmp_path / "nothing")]) == 2
    assert "no such run" in capsys.readouterr().err


@pytest.mark.slow
def test_every_figure_command(run_dir, tmp_path):
    _figures(run_dir[0], tmp_path, ("phases", "smhm", "hotfraction", "gsmf", "accretion", "sfrd",
                                    "scaling"))


@pytest.mark.slow
def test_figures_all_draws_every_figure_in_one_command(run_dir, tmp_path):
    from pesph.analysis.figures import FIGURES

    out = tmp_path / "all"
    assert main(["figures", "all", str(run_dir[0]), "--output", str(out)]) == 0
    summary = json.loads((out / "figures.json").read_text())
    # the synthetic snapshots carry no smoothing lengths: the projection says so and is skipped
    assert list(summary["skipped"]) == ["projection"]
    assert "SmoothingLength" in summary["skipped"]["projection"]
    for name in set(FIGURES) - {"projection"}:
        assert (out / name / f"{name}.json").exists() and list((out / name).glob("*.png")), name
    assert main(["figures", "all", str(run_dir[0]), "--output", str(out)]) == 2   # exists


def _figures(d, tmp_path, names):
    for name in names:
        od = tmp_path / name
        assert main(["figures", name, str(d), "--output", str(od)]) == 0, name
        data = json.loads((od / f"{name}.json").read_text())
        assert (od / f"{name}.csv").read_text().count("\n") >= 2
        assert list(od.glob("*.png"))
        if name == "phases":
            assert (od / "metallicity_map.png").exists()
            fr = next(iter(data["data"].values()))
            for k in range(3):
                assert sum(fr[p][k] for p in ("diffuse", "WHIM", "hot", "condensed", "stars")) == \
                    pytest.approx(1.0)
        if name == "accretion":
            run = data["data"][next(iter(data["data"]))]
            assert run["intervals"][0]["mass"]["hot"] == pytest.approx(30 * 2e7)
            # the last interval: all into the one halo, half wind, half other
            fr = run["by_halo_mass"][f"z_end={1 / A_OUT[-1] - 1:.2f}"]
            i = int(np.nanargmax(fr["total_msun"]))
            assert fr["wind"][i] == pytest.approx(0.5) and fr["other"][i] == pytest.approx(0.5)
