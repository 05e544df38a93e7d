"""The halo and galaxy finders on spatial tiles with a buffer (pesph.analysis.tiles): on small
synthetic boxes with haloes and galaxies across tile faces and around the periodic corner, the
tiled FoF groups, SO haloes and SKID galaxies equal the whole-box ones; a memory bound too
small for one tile is a one-line error naming the least bound that works, which does work."""

import json

import numpy as np
import pytest

from analysis_helpers import OL, OM, nfw_sample, rho_crit, write_cosmo_snapshot
from pesph.analysis import tiles as T
from pesph.analysis.fof import friends_of_friends
from pesph.analysis.galaxies import find_galaxies, find_galaxies_file
from pesph.analysis.haloes import bryan_norman_delta, find_haloes, find_haloes_file
from pesph.analysis.snapshot_data import load_snapshot
from pesph.errors import InputError

A = 0.5


def _clustered(rng, box, n_bg=3000):
    """Uniform background and Gaussian clumps, some centred on tile faces of n = 2 and 3 and
    one on the periodic corner (it wraps over all eight corners of the box)."""
    centres = np.r_[rng.random((14, 3)) * box,
                    [[0.0, 0.0, 0.0], [box / 2, 0.3 * box, 0.7 * box], [box / 3, box / 2, box / 3],
                     [0.99 * box, 2 * box / 3, 0.5 * box]]]
    pts = [rng.random((n_bg, 3)) * box]
    for c in centres:
        pts.append(c + rng.normal(scale=rng.uniform(0.4, 1.2), size=(int(rng.integers(40, 300)), 3)))
    return np.mod(np.concatenate(pts), box)


def _tile_of(grid, x):
    return grid.flat(grid.own(T.wrap(x, grid.box)))


@pytest.mark.parametrize("n, buffer", [(2, None), (3, None), (4, 3.0)])
def test_tiled_fof_equals_the_whole_box(n, buffer):
    rng = np.random.default_rng(11)
    box, ll = 100.0, 0.8
    pos = _clustered(rng, box)
    mass, vel = rng.uniform(1, 2, len(pos)), rng.normal(size=(len(pos), 3))
    whole = friends_of_friends(pos, box, mass=mass, vel=vel, min_members=20, linking_length=ll)
    got = T.fof_in_tiles(pos, box, ll, n, mass=mass, vel=vel, min_members=20, buffer=buffer,
                         rows=1000)
    cat = got.catalogue
    assert len(cat) == len(whole) >= 15
    grid = T.TileGrid(box, n, ll)
    spanning = 0
    for a, b in zip(cat.members, whole.members):
        assert np.array_equal(a, np.sort(b))
        spanning += len(np.unique(_tile_of(grid, pos[a]))) > 1
    assert spanning >= 3                        # groups across tile faces (and the corner)
    corner = [m for m in whole.members if np.all(np.ptp(pos[m], axis=0) > 0.9 * box)]
    assert corner                               # the group wrapped around the periodic corner
    assert np.array_equal(cat.count, whole.count)
    assert np.allclose(cat.mass, whole.mass, rtol=1e-13, atol=0)
    off = (cat.centre_of_mass - whole.centre_of_mass + 0.5 * box) % box - 0.5 * box
    assert np.max(np.abs(off)) < 1e-12 * box
    assert np.allclose(cat.velocity, whole.velocity, rtol=1e-12, atol=1e-14)
    # labels are the smallest member
    assert np.array_equal(got.label, [m[0] for m in cat.members])


def test_every_particle_reaches_the_regions_within_the_buffer():
    rng = np.random.default_rng(5)
    box = 10.0
    for n, buf in ((2, 0.7), (3, 2.0), (4, 4.0), (5, 0.0)):
        grid = T.TileGrid(box, n, buf)
        x = rng.random((2000, 3)) * box
        idx, tile, flags = grid.memberships(x)
        own = _tile_of(grid, x)
        assert np.array_equal(np.sort(idx[(flags & T.OWN) > 0]), np.arange(len(x)))
        assert np.array_equal(tile[(flags & T.OWN) > 0][np.argsort(idx[(flags & T.OWN) > 0])], own)
        for t in range(grid.count):
            lo = grid.lower(t)
            # periodic distance of each point to the tile (0 inside)
            d = np.abs((x - (lo + grid.edge / 2) + box / 2) % box - box / 2) - grid.edge / 2
            cheb = np.max(np.maximum(d, 0.0), axis=1)
            members = np.sort(idx[tile == t])
            assert set(np.flatnonzero(cheb <= buf * (1 - 1e-12))) <= set(members)
            assert set(members) <= set(np.flatnonzero(cheb <= buf * (1 + 1e-12)))
        overlap = np.bincount(idx, minlength=len(x)) > 1
        assert np.array_equal(np.unique(idx[(flags & T.OVERLAP) > 0]), np.flatnonzero(overlap))


def _halo_box(tmp_path, potential=False, seed=4):
    """Four NFW haloes (one on the periodic corner, one on a face of n = 2 and one of n = 3)
    with a background, hot and cold gas, and Plummer galaxies of stars and ISM gas at their
    centres."""
    rng = np.random.default_rng(seed)
    E2 = OM / A**3 + OL
    delta = bryan_norman_delta(OM / A**3 / E2)
    m_vir = np.array([3e12, 2e12, 1.5e12, 1e12])
    r_vir = (3 * m_vir / (4 * np.pi * delta * rho_crit(A))) ** (1 / 3)
    box = 14 * r_vir[0] / A
    centres = np.array([[0.0, 0.0, 0.0], [0.5, 0.27, 0.61], [1 / 3, 0.72, 2 / 3],
                        [0.8, 0.5, 0.2]]) * box
    dm_pos, gas_pos, star_pos, gas_T, gas_rho, gas_sfr = [], [], [], [], [], []
    rho_ism = 0.5 * 1.6726e-24 / 0.76 / 6.7679e-32
    for k, (c, m, r) in enumerate(zip(centres, m_vir, r_vir)):
        off, mp = nfw_sample(int(1500 * m / 1e12), m, r, 8.0, 2.0, rng)
        dm_pos.append(c + off / A)
        gas_pos.append(c + rng.normal(scale=0.3 * r / A, size=(150, 3)))
        gas_T.append(np.r_[np.full(100, 1e6), np.full(50, 3e4)])
        gas_rho.append(np.full(150, rho_ism / 1e3))
        gas_sfr.append(np.zeros(150))
        # a galaxy: 120 stars and 60 star-forming gas particles within ~3 physical kpc
        star_pos.append(c + rng.normal(scale=2.0, size=(120, 3)) / A)
        gas_pos.append(c + rng.normal(scale=2.0, size=(60, 3)) / A)
        gas_T.append(np.full(60, 1e4))
        gas_rho.append(np.full(60, rho_ism))
        gas_sfr.append(np.full(60, 0.02))
    n_bg = int(OM * rho_crit(1.0) / A**3 * (box * A) ** 3 / mp)
    dm_pos.append(rng.random((n_bg, 3)) * box)
    dm = {"pos": np.mod(np.vstack(dm_pos), box)}
    dm["mass"] = np.full(len(dm["pos"]), mp)
    if potential:
        d = np.stack([np.linalg.norm((dm["pos"] - c + box / 2) % box - box / 2, axis=1)
                      for c in centres], 1)
        dm["extra"] = {"Potential": -np.sum(m_vir / 1e12 / (d + 50.0), axis=1)}
    gp = np.mod(np.vstack(gas_pos), box)
    gas = {"pos": gp, "mass": np.full(len(gp), mp / 6), "rho": np.concatenate(gas_rho),
           "T": np.concatenate(gas_T), "sfr": np.concatenate(gas_sfr)}
    sp = np.mod(np.vstack(star_pos), box)
    stars = {"pos": sp, "mass": np.full(len(sp), mp / 10)}
    return write_cosmo_snapshot(tmp_path / "haloes.hdf5", A, box, gas=gas, dm=dm, stars=stars)


def _same_haloes(got, want, exact=False):
    assert len(got) == len(want) >= 4
    for key, w in want.as_columns().items():
        g = got.as_columns()[key]
        if exact or key != "MFoF":
            assert np.array_equal(g, w), key
        else:
            assert np.allclose(g, w, rtol=1e-13, atol=0), key


@pytest.mark.parametrize("potential", [False, True])
def test_so_haloes_on_tiles_equal_the_in_memory_ones(tmp_path, potential):
    path = _halo_box(tmp_path, potential)
    want = find_haloes(load_snapshot(path), min_members=32)
    assert want.attrs["centre"] == ("potential" if potential else "densest")
    # the bound holds the snapshot: the in-memory path, the same catalogue bit for bit
    _same_haloes(find_haloes_file(path, min_members=32, max_memory_mb=256), want, exact=True)
    for n in (2, 3):
        got = find_haloes_file(path, min_members=32, tiles=n, scratch_dir=str(tmp_path))
        assert got.attrs["tiles_so"] == n
        _same_haloes(got, want)
    assert not list(tmp_path.glob(".pesph-tiles-*"))        # the tile files are removed


def test_galaxies_on_tiles_equal_the_in_memory_ones(tmp_path):
    path = _halo_box(tmp_path)
    snap = load_snapshot(path)
    haloes = find_haloes(snap, min_members=32)
    want = find_galaxies(snap, tau=2.0 / A, haloes=haloes)
    assert len(want) == 4
    for n in (2, 3):
        got = find_galaxies_file(path, tau=2.0 / A, haloes=haloes, tiles=n)
        assert got.attrs["tiles"] == n
        assert len(got) == len(want)
        for key, w in want.columns.items():
            if key in ("MGasCold", "MGasHot"):              # sums of another order
                assert np.allclose(got[key], w, rtol=1e-13, atol=0), key
            else:
                assert np.array_equal(got[key], w, equal_nan=True), key
        for a, b in zip(got.members, want.members):
            assert np.array_equal(a["gas"], b["gas"]) and np.array_equal(a["stars"], b["stars"])
            assert np.array_equal(a["gas_ids"], snap.gas.ids[b["gas"]])
        assert got.attrs["potential_evaluations"] == want.attrs["potential_evaluations"]


def test_a_bound_too_small_for_one_tile_names_the_least_that_works(tmp_path, monkeypatch):
    monkeypatch.setattr(T, "MAX_TILES", 6)            # the least bound at 6^3 tiles, fast
    path = _halo_box(tmp_path)
    bound, stages = 0.01, []
    while True:
        try:
            got = find_haloes_file(path, min_members=32, max_memory_mb=bound)
            break
        except InputError as exc:
            msg = str(exc)
            assert "\n" not in msg and msg.startswith(f"--max-memory {bound:g} MiB cannot hold one tile")
            stages.append(msg.split("one tile of the ", 1)[1].split(" of ", 1)[0])
            least = float(msg.rsplit("--max-memory ", 1)[1].split()[0])
            assert least > bound
            bound = least
    # the FoF stage first; the SO stage's buffer follows from the largest FoF group, so it
    # may name a larger bound once the FoF fits; each named bound gets past its stage
    assert stages[0] == "FoF" and len(stages) <= 2 and len(set(stages)) == len(stages)
    assert got.attrs["tiles_so"] >= 2
    _same_haloes(got, find_haloes(load_snapshot(path), min_members=32))


def test_commands_with_a_small_bound_equal_the_whole_snapshot(tmp_path, capsys):
    from pesph.cli import main

    from pesph.analysis.power_spectrum import power_spectrum
    from pesph.cosmology.cli import _load_matter, _power_streamed

    path = str(_halo_box(tmp_path))
    for mm, name in (("256", "whole"), ("3", "tiled")):
        assert main(["analyse", "fof", path, "--output", str(tmp_path / f"fof_{name}"),
                     "--max-memory", mm, "--min-members", "32"]) == 0
    a = json.loads((tmp_path / "fof_whole.json").read_text())
    b = json.loads((tmp_path / "fof_tiled.json").read_text())
    assert a["n_groups"] == b["n_groups"] == 4
    for key in ("mass_msun_h", "count", "centre_kpc_h", "velocity"):
        assert np.allclose(a[key], b[key], rtol=1e-12, atol=1e-12), key
    # the power spectrum's CIC assignment in chunks of 1000 rows
    pos, mass, _, header = _load_matter(path)
    box = float(np.atleast_1d(header["BoxSize"])[0])
    want = power_spectrum(pos / 1e3, mass, box / 1e3, n_mesh=16, n_bins=6)
    got = _power_streamed(path, box, 16, 1000, n_bins=6)
    assert np.allclose(got["power"], want["power"], rtol=1e-10, atol=0, equal_nan=True)
    assert got["shot_noise"] == pytest.approx(want["shot_noise"], rel=1e-12)
    for mm, name in (("256", "whole"), ("3", "tiled")):
        assert main(["analyse", "galaxies", path, "--tau", str(2.0 / A), "--min-members", "32",
                     "--output", str(tmp_path / f"g_{name}.hdf5"), "--max-memory", mm]) == 0
    from pesph.analysis.catalogue import read_catalogue

    a, b = (read_catalogue(tmp_path / f"g_{n}.hdf5") for n in ("whole", "tiled"))
    assert b["Haloes"]["attrs"]["tiles_so"] >= 2
    for group in ("Haloes", "Galaxies"):
        for key, v in a[group].items():
            if key != "attrs":
                assert np.allclose(b[group][key], v, rtol=1e-12, atol=0, equal_nan=True), key


def test_figures_with_a_small_bound_equal_the_in_memory_ones(tmp_path):
    from pesph.analysis.figures import make_figure

    path = str(_halo_box(tmp_path))
    for name in ("smhm", "sfrd"):
        want = make_figure(name, [path], output=str(tmp_path / f"{name}_whole"))
        got = make_figure(name, [path], output=str(tmp_path / f"{name}_tiled"), max_memory_mb=3)
        assert want["files"]
        a = json.loads((tmp_path / f"{name}_whole" / f"{name}.json").read_text())
        b = json.loads((tmp_path / f"{name}_tiled" / f"{name}.json").read_text())
        assert got["files"] and a.keys() == b.keys()
        flat_a, flat_b = _numbers(a), _numbers(b)
        assert len(flat_a) == len(flat_b) > 3
        assert np.allclose(flat_a, flat_b, rtol=1e-12, atol=0, equal_nan=True), name
        assert not list((tmp_path / f"{name}_tiled").glob(".pesph-tiles-*"))


def _numbers(tree) -> np.ndarray:
    """Every number of a JSON tree, in order."""
    out = []

    def walk(x):
        if isinstance(x, dict):
            for k in sorted(x):
                walk(x[k])
        elif isinstance(x, list):
            for v in x:
                walk(v)
        elif isinstance(x, (int, float)) and not isinstance(x, bool):
            out.append(float(x))
        elif x is None:
            out.append(np.nan)

    walk(tree)
    return np.array(out)


def test_the_most_massive_halo_on_tiles(tmp_path):
    from pesph.analysis.projection import most_massive_halo_centre

    path = str(_halo_box(tmp_path))
    want = most_massive_halo_centre(path)
    got = most_massive_halo_centre(path, max_memory_mb=0.5)        # on tiles
    box = load_snapshot(path).box
    off = (got - want + box / 2) % box - box / 2
    assert np.max(np.abs(off)) < 1e-12 * box
    corner = (want + box / 2) % box - box / 2          # the 3e12 Msun halo on the corner
    assert np.linalg.norm(corner) < 0.05 * box
