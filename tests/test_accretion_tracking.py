"""On-the-fly accretion tracking (Huang et al. 2019 §5.3): galaxy membership at each FoF find,
accretion events, the reset of T_max at accretion, restarts, inheritance by stars, one shared
FoF per step with the winds, and a small cosmological run that accretes."""

import io

import numpy as np
import pytest

from frontend_helpers import blast_ic, params_file, read_snapshots
from pesph.subgrid import tracking as trk

_engine = pytest.importorskip("pesph._engine")

ACC_FIELDS = (trk.TMAX_SINCE_FIELD, trk.ACCRETION_TIME_FIELD, trk.ACCRETION_COUNT_FIELD,
              trk.ACCRETION_TMAX_FIELD, trk.IN_GALAXY_FIELD)


def test_accretion_switch_and_its_one_line_errors():
    from pesph.config import config_from_dict
    from pesph.errors import ConfigError
    from pesph.subgrid import RunSetup

    base = {"InitialConditions": {"file": "ic.hdf5"}, "TimeIntegration": {"time_end": 1.0},
            "Cooling": {"enabled": True, "uvb": "none"}}
    cosmo = {**base, "TimeIntegration": {"time_begin": 0.02, "time_end": 1.0},
             "Cosmology": {"enabled": True}, "StarFormation": {"enabled": True}}
    box = RunSetup(box_size=10000.0, type_counts=(512, 512, 0, 0, 0, 0))
    gas_only = RunSetup(box_size=10000.0, type_counts=(512, 0, 0, 0, 0, 0))
    assert trk.accretion_enabled(config_from_dict(cosmo), box)
    assert not trk.accretion_enabled(config_from_dict(cosmo), gas_only)      # no dark matter
    assert not trk.accretion_enabled(config_from_dict(base), box)           # not comoving
    assert not trk.accretion_enabled(config_from_dict({**cosmo, "Tracking": {"accretion": False}}), box)
    m = trk._tracking_module(config_from_dict(cosmo), box)
    # the winds' linking length: 0.04 of the mean dark-matter separation (10 Mpc/8)
    assert m.accretion["link"] == pytest.approx(0.04 * 10000.0 / 8, rel=1e-12)
    assert m.accretion["min_gas_masses"] == 64 and m.accretion["fof_interval"] == 0
    # an explicit switch without dark matter needs a linking length
    on = {**base, "Tracking": {"accretion": True}}
    with pytest.raises(ConfigError, match="Tracking.accretion: .*Winds.linking_length") as err:
        trk._tracking_module(config_from_dict(on, source="run.yml"), gas_only)
    assert "\n" not in str(err.value)
    m = trk._tracking_module(config_from_dict({**on, "Winds": {"linking_length": 0.1}}), gas_only)
    assert m.accretion["link"] == 0.1 and trk.tracking_enabled(config_from_dict(on))


# ---------------------------------------------------------------------- a constructed case
def _clump_engine():
    """A 4^3 clump of cold gas (spacing 0.02, one FoF group for link 0.03) in a unit periodic
    box and one visitor particle, no gravity; every step the same (dt_max) for everyone."""
    from engine_helpers import params

    g = (np.arange(4) - 1.5) * 0.02 + 0.5
    clump = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    pos = np.vstack([clump, [[0.15, 0.5, 0.5]]])
    n = len(pos)
    p = params("density-entropy", "cubic", 32, dt_max=1e-3, time_end=1.0)
    p.tree.rebuild_fraction = 0.0          # the visitor is moved between steps
    e = _engine.Engine(p, pos, np.zeros_like(pos), np.full(n, 1.0 / n), np.full(n, 1e-6),
                       np.zeros(n), np.arange(n, dtype=np.uint64))
    e.add_module("tracking", {"temperature_factor": 1e7, "gamma": 5 / 3, "skip_star_forming": 1.0,
                              "accretion": 1.0, "link": 0.03, "fof_interval": 0.0,
                              "min_mass": 10.0 / n, "nh_factor": 1.0, "galaxy_nh": 0.0,
                              "galaxy_temperature": 1e30})
    return e, n - 1


def test_entering_a_group_is_one_accretion_and_resets_tmax():
    """The visitor enters the clump's group (accreted once while it stays), leaves, is heated
    less than before and comes back: a second accretion whose T_max is only what it reached
    since the first; the never-reset MaximumTemperature keeps the larger one; the clump, a
    group from the first find on, never accretes; the engine restarts between every step."""
    e, v = _clump_engine()
    inside, outside = [0.5 + 0.05, 0.5, 0.5], [0.15, 0.5, 0.5]
    # (position, entropic function A) of the visitor for the next step, after each step
    plan = {0: (outside, 3e2), 1: (inside, 1.0), 3: (outside, 1e2), 5: (inside, 1.0)}
    factor = 1e7
    T_seen, rows, times = [], [], []

    def hook(eng):
        i = int(np.flatnonzero(np.asarray(eng.ids) == v)[0])
        assert eng.active[i]
        T_seen.append(factor * eng.entropy[i] * eng.density[i] ** (2 / 3))
        rows.append({f: float(eng.field(f)[i]) for f in ACC_FIELDS + (trk.TMAX_FIELD,)}
                    | {"time": eng.time})
        clump = np.asarray(eng.ids) != v
        assert np.all(np.asarray(eng.field(trk.IN_GALAXY_FIELD))[clump] == 1.0)
        assert np.all(np.asarray(eng.field(trk.ACCRETION_COUNT_FIELD))[clump] == 0.0)

    for k in range(9):
        e.step(hook)
        times.append(e.time)
        st = e.get_state()
        if k in plan:
            at = np.asarray(st["ids"]) == v
            st["pos"][at] = plan[k][0]
            st["entropy"][at] = st["entropy_pred"][at] = plan[k][1] * st["entropy"][0]
            st.pop("tree_topology", None)
            st.pop("tree_leaves", None)
        p = e.params
        e = _engine.Engine.from_state(p, st)
    assert np.all(np.diff(times) > 0)
    member = [r[trk.IN_GALAXY_FIELD] for r in rows]
    assert member == [0, 0, 1, 1, 0, 0, 1, 1, 1]
    count = [r[trk.ACCRETION_COUNT_FIELD] for r in rows]
    assert count == [0, 0, 1, 1, 1, 1, 2, 2, 2]
    assert rows[2][trk.ACCRETION_TIME_FIELD] == rows[2]["time"]
    assert rows[6][trk.ACCRETION_TIME_FIELD] == rows[6]["time"] > rows[2]["time"]
    assert rows[5][trk.ACCRETION_TIME_FIELD] == rows[2]["time"]
    # the first event's T_max: the largest of steps 0-2 (the heated step 1)
    assert rows[2][trk.ACCRETION_TMAX_FIELD] == pytest.approx(max(T_seen[:3]), rel=1e-12)
    assert max(T_seen[:3]) == pytest.approx(T_seen[1], rel=1e-12)
    # reset at the accretion, then the running maximum of what came after
    assert rows[2][trk.TMAX_SINCE_FIELD] == 0.0
    assert rows[3][trk.TMAX_SINCE_FIELD] == pytest.approx(T_seen[3], rel=1e-12)
    # the second event's T_max: steps 3-6 only, less than the first heating
    assert rows[6][trk.ACCRETION_TMAX_FIELD] == pytest.approx(max(T_seen[3:7]), rel=1e-12)
    assert rows[6][trk.ACCRETION_TMAX_FIELD] < 0.5 * rows[2][trk.ACCRETION_TMAX_FIELD]
    assert rows[-1][trk.TMAX_FIELD] == pytest.approx(max(T_seen), rel=1e-12)
    d = e.module_diagnostics()["tracking"]
    assert d["finds"] == 9 and d["accretions"] == 2


def test_star_forming_particles_keep_their_since_accretion_maximum():
    """T_max since accretion follows MaximumTemperature's rule: frozen while star-forming."""
    e, v = _clump_engine()
    e.declare_field("StarForming", "star_formation", 1, False, [0], 0.0)
    e.field("StarForming")[:] = 1.0
    e.step()
    assert np.all(np.asarray(e.field(trk.TMAX_SINCE_FIELD)) == 0.0)
    assert np.all(np.asarray(e.field(trk.TMAX_FIELD)) == 0.0)
    # star-forming members need no density or temperature cut: the clump is in its group
    clump = np.asarray(e.ids) != v
    assert np.all(np.asarray(e.field(trk.IN_GALAXY_FIELD))[clump] == 1.0)


# ---------------------------------------------------------------------- driver runs
@pytest.fixture(scope="module")
def blast(tmp_path_factory):
    """The blast of test_tracking.py with accretion on: a lattice (spacing 0.125) just too
    sparse to link (0.124) until the blast wave compresses it into groups; conversions and
    spawns make stars."""
    d = tmp_path_factory.mktemp("accretion")
    blast_ic(d / "ic.hdf5", n_side=8)
    params = params_file(d, "ic.hdf5", TimeIntegration={"time_end": 0.03, "courant": 0.1},
                         Tracking={"enabled": True, "accretion": True, "min_galaxy_gas_masses": 3},
                         Winds={"linking_length": 0.124},
                         LifecycleTest={"enabled": True, "convert_probability": 0.01,
                                        "spawn_probability": 0.03, "spawn_fraction": 0.5})
    return d, params


def test_blast_accretes_stars_inherit_and_restart_is_bit_for_bit(blast):
    from pesph.driver import Simulation

    d, params = blast
    history = []
    original = trk.TrackingModule.after_forces

    def record(self, engine):
        ids = np.asarray(engine.ids).copy()
        history.append((engine.time, {f: dict(zip(ids.tolist(), np.asarray(engine.field(f)).tolist()))
                                      for f in ACC_FIELDS}))

    trk.TrackingModule.after_forces = record
    try:
        full = Simulation(params, d / "full", progress_stream=io.StringIO(), threads=1)
        assert full.run()["status"] == "completed"
    finally:
        trk.TrackingModule.after_forces = original
    e = full.engine
    diag = e.module_diagnostics()["tracking"]
    assert diag["finds"] == e.step_count == e.fof_finds         # every step (no PM)
    assert diag["accretions"] > 20
    count = np.asarray(e.field(trk.ACCRETION_COUNT_FIELD))
    when = np.asarray(e.field(trk.ACCRETION_TIME_FIELD))
    assert np.all((count > 0) == (when > 0)) and count.max() >= 1
    # stars hold their parent's accretion fields of the step they formed in
    stars = np.flatnonzero(np.asarray(e.type) == 4)
    assert len(stars) > 5
    born = np.asarray(e.field("StellarFormationTime"))
    parent = np.asarray(e.field("ParentID")).astype(np.int64)
    times = np.array([t for t, _ in history])
    for s in stars:
        k = int(np.argmin(np.abs(times - born[s])))
        for f in ACC_FIELDS:
            assert e.field(f)[s] == history[k][1][f][int(parent[s])], f
    # an interrupted and restarted run writes the same snapshots, new fields included
    steps = e.step_count
    part = Simulation(params, d / "part", progress_stream=io.StringIO(), threads=1)
    assert part.run(max_steps=steps // 2)["status"] == "interrupted"
    cont = Simulation(params, d / "part", restart=True, progress_stream=io.StringIO(), threads=1)
    assert cont.run()["status"] == "completed"
    a, b = read_snapshots(d / "full"), read_snapshots(d / "part")
    assert list(a) == list(b) and len(a) >= 3
    last = a[list(a)[-1]]
    for f in ACC_FIELDS:
        assert f"PartType0/{f}" in last and f"PartType4/{f}" in last
    assert np.any(last[f"PartType0/{trk.ACCRETION_COUNT_FIELD}"] > 0)
    for name in a:
        assert a[name].keys() == b[name].keys()
        for key in a[name]:
            assert np.array_equal(a[name][key], b[name][key]), (name, key)
    assert cont.engine.module_diagnostics()["tracking"]["accretions"] == diag["accretions"]


def test_winds_and_tracking_share_one_fof_per_step(tmp_path):
    """With ezw winds on, the tracking module's find is the winds' find: one FoF per step."""
    from test_winds import _ism_box
    from pesph.driver import Simulation

    params = _ism_box(tmp_path, {"model": "ezw", "linking_length": 0.15, "sigma0_kms": 0.25},
                      TimeIntegration={"time_end": 0.01},
                      Tracking={"enabled": True, "accretion": True})
    sim = Simulation(params, tmp_path / "out", progress_stream=io.StringIO(), threads=1)
    assert sim.run()["status"] == "completed"
    e = sim.engine
    w = next(m for m in sim.modules if m.name == "winds")
    d = e.module_diagnostics()["tracking"]
    assert e.step_count > 3
    assert w.n_fof == d["finds"] == e.fof_finds == e.step_count
    # the winds' galaxy masses come from the shared find: the whole box is one galaxy
    gm = np.asarray(e.field("GalaxyMass"))[np.asarray(e.type) == 0]
    assert np.allclose(gm, np.sum(e.mass), rtol=1e-12)
    # star-forming gas of the resolved group is in the galaxy
    gas = np.asarray(e.type) == 0
    sf = np.asarray(e.field("StarForming")) > 0
    member = np.asarray(e.field(trk.IN_GALAXY_FIELD)) == 1.0
    assert np.count_nonzero(sf & gas) > 100 and np.all(member[sf & gas])


def test_small_cosmological_box_accretes(tmp_path):
    """2 x 8^3 particles in 2 Mpc/h with sigma_8 = 3 (so that gas collapses by z = 9 at this
    resolution), cooling and star formation: accretion is on by default (comoving, star
    formation, dark matter), finds run at the PM steps, and gas is accreted into groups of > 4
    gas masses (the resolved threshold of this test; 64 would be an eighth of the box). A first
    accretion's T_max is the particle's MaximumTemperature when that was reached before it."""
    import yaml

    import h5py
    from pesph.cli import main
    from pesph.driver import Simulation

    assert main(["ic", "cosmo", "--box", "2", "--n", "8", "--gas", "--z-start", "49",
                 "--power-model", "eh98", "--seed", "3", "--sigma-8", "3",
                 "--output", str(tmp_path / "ics.hdf5")]) in (0, None)
    params = {"InitialConditions": {"file": "ics.hdf5", "periodic": True},
              "Hydro": {"preset": "desph"},
              "TimeIntegration": {"time_end": 0.1},
              "Gravity": {"enabled": True, "softening_gas": 10.0, "softening_dm": 10.0},
              "Cosmology": {"enabled": True, "Omega_m": 0.3, "Omega_L": 0.7, "Omega_b": 0.045,
                            "h": 0.7},
              "Cooling": {"enabled": True}, "StarFormation": {"enabled": True},
              "Tracking": {"min_galaxy_gas_masses": 4},
              "Snapshots": {"redshifts": [9.0]},
              "Statistics": {"every_n_steps": 10}, "Restarts": {"every_wall_minutes": 0}}
    (tmp_path / "box.yml").write_text(yaml.safe_dump(params))
    sim = Simulation(tmp_path / "box.yml", tmp_path / "out", progress_stream=io.StringIO(),
                     threads=1)
    assert sim.run()["status"] == "completed"
    e = sim.engine
    d = e.module_diagnostics()["tracking"]
    assert 20 < d["finds"] < e.step_count and d["finds"] == e.fof_finds   # PM steps
    assert d["accretions"] > 20
    typ = np.asarray(e.type)
    keep = (typ == 0) | (typ == 4)
    f = {name: np.asarray(e.field(name))[keep] for name in ACC_FIELDS
         + (trk.TMAX_FIELD, trk.TMAX_TIME_FIELD)}
    at, count = f[trk.ACCRETION_TIME_FIELD], f[trk.ACCRETION_COUNT_FIELD]
    hit = count > 0
    assert np.count_nonzero(hit) > 10 and np.all((at > 0) == hit)
    assert np.all((at[hit] > 0.02) & (at[hit] <= e.time))        # after the start, by the end
    assert len(np.unique(at[hit])) > 3                           # at several finds
    # T_max since the last accretion never exceeds the never-reset maximum
    assert np.all(f[trk.TMAX_SINCE_FIELD] <= f[trk.TMAX_FIELD])
    assert np.all(f[trk.ACCRETION_TMAX_FIELD] <= f[trk.TMAX_FIELD])
    first = (count == 1) & (f[trk.TMAX_TIME_FIELD] <= at)
    assert np.count_nonzero(first) > 5
    np.testing.assert_array_equal(f[trk.ACCRETION_TMAX_FIELD][first], f[trk.TMAX_FIELD][first])
    # first accretions carry the heating before them (measured 10^4.4 - 10^5.2 K); a
    # re-accretion's T_max restarted from 0 at the previous one (0 if star-forming since)
    assert np.all(f[trk.ACCRETION_TMAX_FIELD][count == 1] > 1e3)
    assert np.count_nonzero(count >= 2) > 0
    snap = sorted((tmp_path / "out").glob("snapshot_*.hdf5"))[-1]
    with h5py.File(snap, "r") as h:
        assert np.count_nonzero(h["PartType0"][trk.ACCRETION_TIME_FIELD][()] > 0) > 5


def test_a_restart_without_accretion_continues_without_it():
    """The C++ module of a restart file keeps its parameters: a tracking module configured for
    accretion (Tracking.accretion null resolved to on, as for the stored parameters of a run
    made before accretion tracking) attached to a restored module without it declares no
    accretion fields and asks for no galaxy finds."""
    e, _ = _clump_engine()
    st = e.get_state()
    st["modules"] = {k: {**m, "params": {p: v for p, v in m["params"].items()
                                         if p in ("temperature_factor", "gamma", "skip_star_forming")}}
                     for k, m in st["modules"].items()}
    st["module_fields"] = {k: f for k, f in st["module_fields"].items()
                           if f["name"] in (trk.TMAX_FIELD, trk.TMAX_TIME_FIELD)}
    for name in ACC_FIELDS:
        st.pop(name, None)
    old = _engine.Engine.from_state(e.params, st)
    assert "finds" not in old.module_diagnostics()["tracking"]
    mod = trk.TrackingModule(0.588, 1e5, 5 / 3, accretion={"link": 0.03, "fof_interval": 0,
                                                          "min_gas_masses": 4, "nh_factor": 1.0})
    mod.attach(old)
    assert mod.accretion is None and {f.name for f in mod.fields} == {trk.TMAX_FIELD, trk.TMAX_TIME_FIELD}
    assert trk.ACCRETION_TIME_FIELD not in {f["name"] for f in old.field_specs}
    old.step()
    assert old.fof_finds == 0
