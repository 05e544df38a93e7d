"""Restarts continue bit for bit: N steps + restart + M steps == N + M uninterrupted steps."""

import csv
import io
import signal

import h5py
import numpy as np
import pytest

from frontend_helpers import blast_ic, params_file
from pesph.config import load_config, to_engine_params
from pesph.driver import Simulation
from pesph.errors import InputError
from pesph.io import read_ic, read_restart, write_restart

pytest.importorskip("pesph._engine")

ARRAYS = ("pos", "vel", "u", "entropy", "density", "pressure_density", "pressure", "h",
          "alpha", "div_v", "acc", "dAdt", "timebin", "ids")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("restart")
    blast_ic(d / "ic.hdf5", n_side=8)
    params = params_file(d, "ic.hdf5", Hydro={"preset": "pesph-cd10-ac"}, Kernel={"n_ngb": 48},
                         TimeIntegration={"time_end": 0.03, "courant": 0.05},
                         Snapshots={"delta_time": 0.01})
    return d, params


def test_engine_state_through_restart_file_is_bit_for_bit(setup, tmp_path):
    from pesph import _engine

    d, params = setup
    cfg = load_config(params)
    ic = read_ic(cfg.InitialConditions.file, True)
    prm = to_engine_params(cfg, ic["box_size"])

    def fresh():
        return _engine.Engine(prm, ic["pos"], ic["vel"], ic["mass"], ic["u"], ic["h"], ic["ids"])

    a, b = fresh(), fresh()
    n_first, n_more = 7, 9
    for _ in range(n_first):
        a.step()
        b.step()
    write_restart(tmp_path / "r.hdf5", b.get_state(), cfg, {})
    del b
    c = _engine.Engine.from_state(prm, read_restart(tmp_path / "r.hdf5").state)
    for _ in range(n_more):
        a.step()
        c.step()
    assert a.step_count == c.step_count == n_first + n_more
    assert a.ti_current == c.ti_current and a.time == c.time
    for name in ARRAYS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(c, name))
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert a.conserved() == c.conserved()


def read_snapshots(directory):
    out = {}
    for path in sorted(directory.glob("snapshot_*.hdf5")):
        with h5py.File(path, "r") as f:
            out[path.name] = ({k: f["PartType0"][k][()] for k in f["PartType0"]},
                              f["Header"].attrs["Time"])
    return out


def read_csv(path):
    with open(path) as f:
        return list(csv.reader(f))


def test_driver_interrupt_and_restart_match_uninterrupted_run(setup):
    d, params = setup
    full = Simulation(params, d / "full", progress_stream=io.StringIO())
    res_full = full.run()
    assert res_full["status"] == "completed"
    total_steps = full.engine.step_count
    assert total_steps > 10

    part = Simulation(params, d / "part", progress_stream=io.StringIO())
    res = part.run(max_steps=total_steps // 2)
    assert res["status"] == "interrupted"
    assert res["restart"] == d / "part" / "restart" / "restart.hdf5"
    meta = read_restart(res["restart"]).meta
    assert meta["step"] == total_steps // 2 and meta["reason"] == "stop"
    # The interrupted run wrote only the snapshots due before the stop.
    assert len(list((d / "part").glob("snapshot_*.hdf5"))) < len(res_full["snapshots"])

    cont = Simulation(params, d / "part", restart=True, progress_stream=io.StringIO())
    res2 = cont.run()
    assert res2["status"] == "completed"
    assert cont.engine.step_count == total_steps and res2["steps"] == total_steps - total_steps // 2

    a, b = read_snapshots(d / "full"), read_snapshots(d / "part")
    assert list(a) == list(b) and len(a) == 4
    for name in a:
        assert a[name][1] == b[name][1]
        for field, arr in a[name][0].items():
            assert np.array_equal(arr, b[name][0][field]), (name, field)
    # Statistics agree row for row (same steps, same numbers, same E0).
    assert read_csv(d / "full" / "statistics.csv") == read_csv(d / "part" / "statistics.csv")
    steps = [int(r[0]) for r in read_csv(d / "part" / "timings.csv")[1:]]
    assert steps == list(range(1, total_steps + 1))

    # Restarting a completed run does nothing.
    again = Simulation(params, d / "part", restart=True, progress_stream=io.StringIO()).run()
    assert again["status"] == "completed" and again["steps"] == 0


def test_sigint_sets_flag_and_stops_at_step_boundary(setup):
    d, params = setup
    sim = Simulation(params, d / "sigint", progress_stream=io.StringIO())
    original_step = None

    def wrapped_build():
        engine = Simulation._build_engine(sim)
        nonlocal original_step
        original_step = engine.step

        class Proxy:
            def __getattr__(self, name):
                return getattr(engine, name)

            def step(self):
                info = original_step()
                if engine.step_count == 3:
                    signal.raise_signal(signal.SIGINT)  # as if the user pressed Ctrl-C
                return info

        return Proxy()

    sim._build_engine = wrapped_build
    # The handler in place before the run (Python's default, or SIG_IGN where the test runner was
    # started in the background by a non-interactive shell) must be restored after it.
    before = signal.getsignal(signal.SIGINT)
    res = sim.run()
    assert res["status"] == "interrupted" and sim.engine.step_count == 3
    assert read_restart(res["restart"]).meta["step"] == 3
    assert signal.getsignal(signal.SIGINT) == before  # handler restored


def test_periodic_restart_by_wall_clock(setup):
    d, _ = setup
    params = params_file(d, "ic.hdf5", name="periodic.yml",
                         TimeIntegration={"time_end": 0.01, "courant": 0.05},
                         Restarts={"every_wall_minutes": 1e-9})
    res = Simulation(params, d / "periodic", progress_stream=io.StringIO()).run()
    restart = d / "periodic" / "restart" / "restart.hdf5"
    assert res["restart"] == restart and read_restart(restart).meta["reason"] == "end"
    assert read_restart(restart.with_name("restart.hdf5.bak")).meta["reason"] == "periodic"


def test_restart_without_restart_file(tmp_path):
    with pytest.raises(InputError, match=r"no readable restart file in .*restart; run without "
                                         r"--restart first"):
        Simulation(None, tmp_path, restart=True)
