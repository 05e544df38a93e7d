"""SKID-style galaxies (Kereš et al. 2005 §2.3) on synthetic snapshots: separated clumps are
separate galaxies with their masses, an unbound stream through a galaxy is removed, satellites
in a halo are flagged, and the galaxy properties follow their particles."""

import numpy as np
import pytest

from analysis_helpers import OB, OM, OL, nfw_sample, rho_crit, write_cosmo_snapshot
from pesph.analysis.galaxies import SOLAR_OXYGEN, find_galaxies
from pesph.analysis.haloes import bryan_norman_delta, find_haloes
from pesph.analysis.snapshot_data import load_snapshot

A = 0.5


def _plummer(n, b, rng):
    r = b / np.sqrt(rng.random(n) ** (-2 / 3) - 1)
    r = np.minimum(r, 10 * b)
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None] * r[:, None]


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    rng = np.random.default_rng(3)
    E2 = OM / A**3 + OL
    m_h = 1e12
    r_vir = (3 * m_h / (4 * np.pi * bryan_norman_delta(OM / A**3 / E2) * rho_crit(A))) ** (1 / 3)
    box = 8 * r_vir / A
    c1, c2 = np.array([0.25, 0.3, 0.5]) * box, np.array([0.75, 0.7, 0.5]) * box
    csat = c1 + np.array([0.5 * r_vir / A, 0, 0])
    dm_pos, dm_m = [], []
    for c in (c1, c2):
        off, mp = nfw_sample(3000, m_h, r_vir, 10.0, 2.0, rng)
        dm_pos.append(np.mod(c + off / A, box))
        dm_m.append(np.full(3000, mp))
    n_bg = int(OM * rho_crit(1.0) / A**3 * (box * A) ** 3 / mp)
    dm_pos.append(rng.random((n_bg, 3)) * box)
    dm_m.append(np.full(n_bg, mp))
    # galaxies: Plummer spheres of stars (scale b, physical kpc) and cold ISM gas
    spec = [(c1, 800, 1e7, 120, 3.0), (c2, 500, 1e7, 80, 3.0), (csat, 150, 1e7, 40, 1.5)]
    s_pos, s_m, s_v, g_pos, g_m, sfr, oxy = [], [], [], [], [], [], []
    for c, ns, ms, ng, b in spec:
        s_pos.append(np.mod(c + _plummer(ns, b, rng) / A, box))
        s_m.append(np.full(ns, ms))
        s_v.append(np.zeros((ns, 3)))
        g_pos.append(np.mod(c + _plummer(ng, b, rng) / A, box))
        g_m.append(np.full(ng, 2 * ms))
        sfr.append(np.r_[np.full(ng // 2, 0.01), np.full(ng - ng // 2, 0.03)])
        oxy.append(np.r_[np.full(ng // 2, 0.5 * SOLAR_OXYGEN), np.full(ng - ng // 2, SOLAR_OXYGEN)])
    # an unbound stream: 40 stars crossing galaxy 1 at 3000 km/s
    t = np.linspace(-4, 4, 40)
    stream = np.mod(c1 + np.outer(t, [0.0, 1.0, 0.0]) / A, box)
    s_pos.append(stream)
    s_m.append(np.full(40, 1e7))
    s_v.append(np.tile([0.0, 3000.0, 0.0], (40, 1)))
    # hot diffuse halo gas (not galaxy gas) around galaxy 1, inside its outermost member radius
    hot_pos = np.mod(c1 + _plummer(100, 3.0, rng) / A, box)
    gp = np.vstack(g_pos + [hot_pos])
    ng_gal = sum(len(x) for x in g_pos)
    rho_ism = 0.5 * 1.6726e-24 / 0.76 / 6.7679e-32   # n_H = 0.5 cm^-3 in Msun / kpc^3
    gas = {"pos": gp, "mass": np.r_[np.concatenate(g_m), np.full(100, 1e7)],
           "rho": np.r_[np.full(ng_gal, rho_ism), np.full(100, rho_ism / 1e4)],
           "T": np.r_[np.full(ng_gal, 1e4), np.full(100, 1e6)],
           "sfr": np.r_[np.concatenate(sfr), np.zeros(100)],
           "extra": {"OxygenAbundance": np.r_[np.concatenate(oxy), np.zeros(100)]}}
    stars = {"pos": np.vstack(s_pos), "mass": np.concatenate(s_m), "vel": np.vstack(s_v)}
    dm = {"pos": np.vstack(dm_pos), "mass": np.concatenate(dm_m)}
    d = tmp_path_factory.mktemp("gal")
    snap = load_snapshot(write_cosmo_snapshot(d / "gal.hdf5", A, box, gas=gas, dm=dm, stars=stars))
    haloes = find_haloes(snap, min_members=100)
    gals = find_galaxies(snap, tau=2.0 / A, haloes=haloes)
    return snap, haloes, gals, spec


def test_clumps_are_separate_galaxies_with_their_masses(system):
    snap, haloes, gals, spec = system
    assert len(gals) == 3
    for i, (c, ns, ms, ng, b) in enumerate(spec):
        # the Plummer spheres are cut at 10 b; a few outermost particles may stay unlinked
        assert gals["MStars"][i] == pytest.approx(ns * ms, rel=0.03)
        assert gals["MGasISM"][i] == pytest.approx(ng * 2 * ms, rel=0.05)
        off = (gals["Centre"][i] - c + 0.5 * snap.box) % snap.box - 0.5 * snap.box
        assert np.linalg.norm(off) * A < 0.3 * b
    assert gals.attrs["n_groups_before_unbinding"] >= 3


def test_unbound_stream_is_removed(system):
    snap, haloes, gals, spec = system
    stream_ids = set(range(len(snap.stars) - 40, len(snap.stars)))
    members = set(gals.members[0]["stars"].tolist())
    assert not (members & stream_ids)
    # and without unbinding they would have been grouped with it: they pass through its centre
    assert gals["MStars"][0] < spec[0][1] * spec[0][2] + 1


def test_hosts_centrals_satellites_and_properties(system):
    snap, haloes, gals, spec = system
    assert len(haloes) == 2
    h1 = int(np.argmin(np.linalg.norm((haloes.centre - spec[0][0] + 0.5 * snap.box) % snap.box
                                      - 0.5 * snap.box, axis=1)))
    assert gals["HostHalo"].tolist() == [h1, 1 - h1, h1]
    assert gals["Central"].tolist() == [1, 1, 0]
    assert gals["Satellite"].tolist() == [0, 0, 1]
    # SFR of the members, sSFR per Gyr, SFR-weighted O: (0.01 * 0.5 + 0.03 * 1) / 0.04 = 0.875
    for i, (c, ns, ms, ng, b) in enumerate(spec):
        sfr = (ng // 2) * 0.01 + (ng - ng // 2) * 0.03
        assert gals["SFR"][i] == pytest.approx(sfr, rel=0.06)
        assert gals["sSFR"][i] == pytest.approx(gals["SFR"][i] / gals["MStars"][i] * 1e9, rel=1e-12)
        assert gals["OxygenZ"][i] == pytest.approx(
            (0.01 * 0.5 * (ng // 2) + 0.03 * (ng - ng // 2)) / sfr, rel=0.05)
    # galaxy 1's hot gas: the diffuse hot particles inside its outermost member radius
    assert 0 < gals["MGasHot"][0] <= 100 * 1e7
    assert gals["MGasHot"][1] == 0


def test_cxx_sliding_matches_the_numpy_reference(system):
    from pesph.analysis.galaxies import move_to_maxima, move_to_maxima_numpy
    from pesph.analysis.phases import galaxy_gas

    snap = system[0]
    sel = galaxy_gas(snap.gas)
    pos = np.vstack([snap.gas.pos[sel], snap.stars.pos])
    mass = np.r_[snap.gas.mass[sel], snap.stars.mass]
    tau = 2.0 / A
    ref = move_to_maxima_numpy(pos, mass, snap.box, tau)
    for threads in (1, 2):
        got = move_to_maxima(pos, mass, snap.box, tau, threads=threads)
        d = np.linalg.norm((got - ref + 0.5 * snap.box) % snap.box - 0.5 * snap.box, axis=1)
        # the same steps in another summation order: equal to round-off along almost every path
        assert np.mean(d < 1e-6 * tau) > 0.99 and np.all(d < 2 * tau), (threads, np.max(d))
        if threads == 1:
            one = got
        else:
            assert np.array_equal(got, one)     # independent of the thread count


def test_softened_potential_against_direct_numpy():
    from pesph.analysis.galaxies import G_KPC_KMS, _potential

    rng = np.random.default_rng(0)
    box, a, eps = 100.0, 0.5, 0.3
    src = rng.random((200, 3)) * box
    mass = rng.random(200) * 1e8
    tgt = rng.random((50, 3)) * box
    dx = (tgt[:, None, :] - src[None, :, :] + 0.5 * box) % box - 0.5 * box
    ref = -G_KPC_KMS * np.sum(mass / np.sqrt(a**2 * np.sum(dx**2, axis=2) + eps**2), axis=1)
    assert np.allclose(_potential(tgt, src, mass, box, a, eps), ref, rtol=1e-12)


def test_cxx_fof_partition_equals_the_pair_list_fof():
    from pesph.analysis.fof import fof_labels
    from pesph.analysis.galaxies import link_groups

    rng = np.random.default_rng(4)
    box = 50.0
    # clumps (some across the periodic boundary), filaments and a uniform background
    pos = np.vstack([rng.normal(c, 0.4, size=(300, 3)) for c in ([1, 1, 1], [25, 25, 49.8], [10, 40, 5])]
                    + [rng.random((2000, 3)) * box])
    pos = np.mod(pos, box)
    for link in (0.3, 1.0, 3.0):
        a, b = link_groups(pos, box, link), fof_labels(pos, box, link)
        # the same partition: a one-to-one map between the labels
        pairs = np.unique(np.stack([a, b], axis=1), axis=0)
        assert len(pairs) == len(np.unique(a)) == len(np.unique(b)), link


def _plummer_sphere(n, b, rng):
    """Positions of a Plummer (1911) sphere of scale b, cut at 10 b."""
    return _plummer(n, b, rng)


def test_tree_potential_against_direct_summation():
    """The unbinding's Barnes-Hut potential (k-d tree, monopoles) against direct summation for a
    Plummer sphere in a uniform background, targets inside and around it: theta = 0 is the
    direct sum to round-off; theta = 0.5 (the default) is within 0.2 % everywhere and 0.05 %
    rms; theta = 1 within 2 %."""
    from pesph.analysis.galaxies import _potential, tree_potential

    rng = np.random.default_rng(5)
    box, a, eps = 1000.0, 0.5, 0.5
    c = np.array([990.0, 500.0, 10.0])                     # across two periodic faces
    src = np.vstack([np.mod(c + _plummer_sphere(4000, 5.0, rng), box),
                     np.mod(c + (rng.random((2000, 3)) - 0.5) * 200, box)])
    mass = np.r_[np.full(4000, 1e7), rng.random(2000) * 2e6]
    tgt = np.mod(c + rng.normal(scale=20.0, size=(300, 3)), box)
    ref = _potential(tgt, src, mass, box, a, eps)
    assert np.allclose(tree_potential(tgt, src, mass, box, a, eps, c, theta=0.0), ref, rtol=1e-12)
    for theta, worst, rms in ((0.5, 2e-3, 5e-4), (1.0, 2e-2, 5e-3)):
        err = tree_potential(tgt, src, mass, box, a, eps, c, theta=theta) / ref - 1
        assert np.max(np.abs(err)) < worst and np.sqrt(np.mean(err**2)) < rms, (theta, err)


def _snap(box, a, dm_pos, dm_mass, star_pos, star_mass, star_vel):
    from pesph.analysis.snapshot_data import Kind, Snapshot

    dm = Kind(dm_pos, dm_mass, np.zeros_like(dm_pos), np.arange(len(dm_mass)))
    stars = Kind(star_pos, star_mass, star_vel, np.arange(len(star_mass)))
    return Snapshot("synthetic", a, box, 0.7, OM, OL, OB, gas=Kind.empty(), dm=dm, stars=stars)


def test_unbinding_recomputes_the_potential_as_members_leave():
    """A bound core (4e9 Msun), a stream crossing it at +-300 km/s (5e8 Msun, unbound) and light
    particles on the stream's line, moving across it, bound only by the stream's mass (their
    energy is E_core + phi_stream / 2: negative with the stream, positive without). The stream
    leaves first (the most unbound); with its mass gone from the recomputed potential the
    light particles are unbound and leave too, where a potential kept fixed would keep them.
    Every removal cadence (one at a time, a tenth, all the unbound at once) ends the same."""
    from pesph.analysis.galaxies import G_KPC_KMS, unbind

    rng = np.random.default_rng(6)
    box, a, tau = 5000.0, 1.0, 1.0
    c = np.array([2500.0, 2500.0, 2500.0])
    r = 1.0 / np.sqrt(rng.random(400) ** (-2 / 3) - 1)            # Plummer, b = 1 kpc, r < 3
    r = np.where(r < 3, r, rng.random(400) * 3)
    u = rng.normal(size=(400, 3))
    core = c + u / np.linalg.norm(u, axis=1)[:, None] * r[:, None]
    stream = c + np.outer(np.linspace(-3, 3, 100), [1.0, 0, 0])
    light = c + np.c_[np.r_[np.linspace(-2.5, -0.5, 20), np.linspace(0.5, 2.5, 20)],
                      np.full(40, 0.05), np.zeros(40)]
    m = np.r_[np.full(400, 1e7), np.full(100, 5e6), np.full(40, 1e5)]

    def phi(x, src, ms):
        d = np.linalg.norm(x[:, None, :] - src[None, :, :], axis=2)
        return -G_KPC_KMS * np.sum(ms / np.sqrt(d**2 + tau**2), axis=1)

    phi_core, phi_stream = phi(light, core, m[:400]), phi(light, stream, m[400:500])
    v_light = np.sqrt(-2 * (phi_core + 0.5 * phi_stream))
    vel = np.vstack([np.zeros((400, 3)), np.outer(np.resize([300.0, -300.0], 100), [1.0, 0, 0]),
                     np.outer(v_light * np.resize([1.0, -1.0], 40), [0, 0, 1.0])])
    pos = np.vstack([core, stream, light])
    snap = _snap(box, a, rng.random((1000, 3)) * box, np.full(1000, 1.0), pos, m, vel)
    all_index = 1000 + np.arange(len(pos))
    for fraction in (0.0, 0.1, 1.0):
        (kept,), n_evals = unbind(snap, pos, m, vel, all_index, [np.arange(len(pos))], tau, 16,
                                  fraction=fraction)
        assert set(kept.tolist()) <= set(range(400)), fraction       # stream and light gone
        assert len(kept) >= 398, (fraction, len(kept))                # the core stays
        assert n_evals >= 2
        (two,), _ = unbind(snap, pos, m, vel, all_index, [np.arange(len(pos))], tau, 16,
                           fraction=fraction, threads=2)
        assert np.array_equal(two, kept)                             # any thread count
    # with a potential kept fixed at the first evaluation the light particles would stay bound
    assert np.all(0.5 * v_light**2 + phi_core + phi_stream < 0)


def test_sliding_converges_in_few_steps():
    """SKID's stopping rule: a particle stops once it moved less than tau over `history`
    steps of tau / 2 (it oscillates in a well of size tau). Two Plummer clumps 40 tau apart:
    every particle stops near its clump's density maximum (within 2 tau of the centre, the
    sampled maximum being off the centre), the friends-of-friends of the stopped positions
    (linking length tau) are the two clumps, and each particle took at most
    (distance / (tau / 2) + 8) steps, far below max_steps."""
    from pesph import _engine
    from pesph.analysis.galaxies import link_groups

    rng = np.random.default_rng(7)
    box, tau = 200.0, 1.0
    cs = [np.array([50.0, 50, 50]), np.array([90.0, 50, 50])]
    pos = np.mod(np.vstack([c + _plummer(500, 1.5, rng) for c in cs]), box)
    mass = np.ones(len(pos))
    out, steps = _engine.skid_slide(pos, mass, pos, box, tau, 64, 300, 4, 1, True)
    for k, c in enumerate(cs):
        d0 = np.linalg.norm(pos[500 * k:500 * (k + 1)] - c, axis=1)
        d1 = np.linalg.norm(out[500 * k:500 * (k + 1)] - c, axis=1)
        s = steps[500 * k:500 * (k + 1)]
        assert np.all(d1 < 2 * tau), np.max(d1)
        assert np.all(s <= 2 * d0 / tau + 8) and np.all(s >= 5), (s.max(), d0.max())
    labels = link_groups(out, box, tau)
    assert len(np.unique(labels[:500])) == len(np.unique(labels[500:])) == 1
    assert labels[0] != labels[500]
    assert steps.max() < 300


def test_unbinding_in_batches_equals_one_call(system, monkeypatch):
    """The groups go to the C++ in batches bounded by their background size: one group per
    batch gives the same galaxies, members and masses as one call."""
    import pesph.analysis.galaxies as galaxies

    snap, haloes, gals, spec = system
    monkeypatch.setattr(galaxies, "BATCH_ENTRIES", 1)
    again = galaxies.find_galaxies(snap, tau=2.0 / A, haloes=haloes)
    assert len(again) == len(gals)
    for k in ("MStars", "MGas", "NMembers"):
        assert np.array_equal(again[k], gals[k]), k
    for a, b in zip(again.members, gals.members):
        assert np.array_equal(a["stars"], b["stars"]) and np.array_equal(a["gas"], b["gas"])


def test_support_cap_keeps_distant_particles_where_they_are():
    """With fewer sources than n_smooth near it, a particle's support reaches the next clump
    however far (SKID's k-nearest support) and it slides there; with h_max the support is capped
    and a particle with no source within h_max stays put, while the clump (its particles within
    4 tau of the centre) still converges."""
    from pesph.analysis.galaxies import move_to_maxima

    rng = np.random.default_rng(8)
    box, tau = 200.0, 1.0
    c = np.array([50.0, 50, 50])
    clump = c + _plummer(300, 1.5, rng)
    lone = c + np.array([[30.0, 0, 0], [0, -25.0, 0]])      # 25-30 tau away
    pos = np.mod(np.vstack([clump, lone]), box)
    free = move_to_maxima(pos, np.ones(len(pos)), box, tau)
    capped = move_to_maxima(pos, np.ones(len(pos)), box, tau, h_max=8 * tau)
    assert np.all(np.linalg.norm(free[-2:] - c, axis=1) < 2 * tau)         # slid to the clump
    assert np.array_equal(capped[-2:], pos[-2:])                              # stayed
    near = np.linalg.norm(clump - c, axis=1) < 4 * tau          # the clump, not its outliers
    assert near.sum() > 240
    assert np.all(np.linalg.norm(capped[:300][near] - c, axis=1) < 2 * tau)
