"""What the engine stores per particle and what it recomputes (docs/architecture.md "What is
stored per particle"): the recomputed values equal the stored ones they replace, restart states
of the earlier layout still continue bit for bit, and the bin of a time-step is the exact
binary exponent."""

import math

import numpy as np
import pytest

from engine_helpers import engine, lattice, params
from pesph import _engine


def _box(formulation="pressure-entropy", kernel="quintic", n_ngb=64, **kw):
    pos = lattice(10, jitter=0.3, seed=2)
    rng = np.random.default_rng(3)
    u = 1.0 + (np.linalg.norm(pos - 0.5, axis=1) < 0.25)
    return engine(params(formulation, kernel, n_ngb, **kw), pos, 0.05 * rng.normal(size=pos.shape), u=u)


@pytest.mark.parametrize("formulation,kernel,n_ngb", [("pressure-entropy", "quintic", 64),
                                                      ("density-entropy", "cubic", 32)])
def test_computed_thermodynamics_match_the_stored_ones_of_a_conduction_run(formulation, kernel, n_ngb):
    """Without conduction u and the pressure are computed (from c, Y or rho); with it they are
    stored, as update_thermo computes them. Both runs have the same dynamics up to the
    conduction term, so compare each run's computed values with its own definitions."""
    e = _box(formulation, kernel, n_ngb)
    for _ in range(2):
        e.step()
    g = e.params.hydro.gamma
    c = np.asarray(e.sound_speed)
    u = np.asarray(e.u)
    np.testing.assert_allclose(u, c * c / (g * (g - 1.0)), rtol=0, atol=0)
    rho_th = np.asarray(e.pressure_density)
    P = np.asarray(e.pressure)
    # u = P / ((gamma - 1) rho_thermo), c^2 = gamma P / rho_thermo, A = P / rho_thermo^gamma
    np.testing.assert_allclose(u, P / ((g - 1.0) * rho_th), rtol=1e-13)
    if formulation == "density-entropy":
        np.testing.assert_array_equal(rho_th, np.asarray(e.density))
    # the conduction run stores them: its views agree with the same relations
    ec = _box(formulation, kernel, n_ngb, Conduction={"enabled": True})
    ec.step()
    uc, Pc, cc = np.asarray(ec.u), np.asarray(ec.pressure), np.asarray(ec.sound_speed)
    np.testing.assert_allclose(uc, cc * cc / (g * (g - 1.0)), rtol=1e-13)
    np.testing.assert_allclose(uc, Pc / ((g - 1.0) * np.asarray(ec.pressure_density)), rtol=1e-13)


def test_a_restart_state_of_the_earlier_layout_continues_bit_for_bit():
    """States written before the time-step cap became a bin (dt_limit, float64 diagnostics,
    the stored rho_thermo and derived force arrays) restore and continue as the current one."""
    p = params("pressure-entropy", "quintic", 64, limiter=True, dt_max=0.05)
    e = _box(limiter=True, dt_max=0.05)
    for _ in range(3):
        e.step()
    state = e.get_state()
    old = dict(state)
    n = int(old["n"])
    del old["bin_limit"]
    old["dt_limit"] = np.full(n, np.inf)
    old["n_eff"] = np.asarray(old["n_eff"], dtype=np.float64)
    old["dE_dA"] = np.asarray(old["dE_dA"], dtype=np.float64)
    for name in ("rho_thermo", "h_inv", "inv_x", "q_over_x"):
        old[name] = np.ones(n)
    a = _engine.Engine.from_state(p, state)
    b = _engine.Engine.from_state(p, old)
    for _ in range(4):
        a.step()
        b.step()
    for name in ("pos", "vel", "entropy", "h", "density", "timebin", "dAdt"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), err_msg=name)


def test_bin_of_a_time_step_is_the_binary_exponent():
    """bin_for_ticks: the largest b with 2^b <= dt_ticks, capped at max_bin (0 below 2)."""
    mx = _engine.max_bin
    for e in range(0, mx + 3):
        x = math.ldexp(1.0, e)
        for v, want in ((x, min(e, mx)), (math.nextafter(x, 0.0), min(e - 1, mx)),
                        (math.nextafter(x, math.inf), min(e, mx))):
            want = max(want, 0) if v >= 2.0 else 0
            assert _engine.timeline_bin_for_ticks(v) == want, (v, want)
    assert _engine.timeline_bin_for_ticks(math.inf) == mx
    assert _engine.timeline_bin_for_ticks(math.nan) == 0
    assert _engine.timeline_bin_for_ticks(1.999) == 0
