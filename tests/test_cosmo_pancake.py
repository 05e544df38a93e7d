"""Zel'dovich pancake: gas + dark matter, EdS, TreePM + comoving integration in the engine.

One plane wave along x (lambda = 64 Mpc/h, z_i = 100, caustic at a_c = 0.5), 2 x 24 x 6 x 6
particles (setup: tools/validation/cosmo_pancake.py; write-up: docs/validation-cosmology.md).
The Zel'dovich solution is exact for a plane wave until shell crossing. Tolerances are the measured
errors (comments) with a margin; the dominant error is a PM force error on the lattice (even
harmonics of the mode, ~3 % of the force, see the write-up), not the time integration.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools" / "validation"))
cosmo_pancake = pytest.importorskip("cosmo_pancake")


@pytest.fixture(scope="module")
def pancake():
    return cosmo_pancake.Pancake(n=24, n_mesh=48, softening=0.3)


def test_pancake_before_physical_turnaround(pancake):
    p = pancake
    p.run_to(0.2)  # b = D/D_c = 0.4: the flow still expands physically everywhere
    c = p.compare()
    # measured: DM x_max 0.044 (rms 0.024) of the displacement amplitude b/k, w_max 0.045
    for sp in ("dm", "gas"):
        assert c[sp]["x_max"] < 0.06 and c[sp]["x_rms"] < 0.035, (sp, c[sp])
        assert c[sp]["w_max"] < 0.06 and c[sp]["w_rms"] < 0.04, (sp, c[sp])
        assert c[sp]["transverse_w_max"] < 0.01
    # the cold gas follows the dark matter: its own fundamental-mode amplitude within 1 %
    pos = p.by_id("pos")[:, 0]
    s = p.q[:, 0] - 0.5 * p.L
    x_za = p.solution(p.q[:, 0], p.engine.time)[0]
    dx = (pos - x_za + 0.5 * p.L) % p.L - 0.5 * p.L
    amp = p.b(p.engine.time) / p.k
    h1 = [2 * np.mean(dx[p.types == t] * np.sin(p.k * s[p.types == t])) / amp for t in (0, 1)]
    assert abs(h1[0] - h1[1]) < 0.01 and abs(h1[1]) < 0.03  # measured 0.020 (gas), 0.014 (DM)
    # gas density vs rho_bar / (1 - b cos kq): measured L1 0.019, max 0.067
    assert c["gas"]["rho_L1"] < 0.03 and c["gas"]["rho_max_rel"] < 0.1
    # no converging pair yet: the entropy is exactly conserved, T = T_i (rho/rho_bar)^(2/3) (a_i/a)^2
    assert c["gas"]["dA_max"] == 0.0
    lo, med, hi = c["gas"]["u_over_adiabatic"]  # = (rho_sph / rho_ZA)^(2/3); measured 0.99..1.04
    assert 0.97 < lo and hi < 1.07 and abs(med - 1) < 0.02


def test_pancake_near_the_caustic(pancake):
    p = pancake
    p.run_to(0.4)  # b = 0.8
    c = p.compare()
    # measured: DM x_max 0.047 (rms 0.026), w_max 0.049 (rms 0.027) with eps = 0.3 spacing
    assert c["dm"]["x_max"] < 0.06 and c["dm"]["w_max"] < 0.07
    assert c["gas"]["x_max"] < 0.06 and c["gas"]["w_max"] < 0.13  # measured 0.045, 0.097
    gas = p.types == 0
    s = (p.q[gas, 0] - 0.5 * p.L)
    b = p.b(p.engine.time)
    dens = p.solution(p.q[gas, 0], p.engine.time)[2]
    rho = p.by_id("density")[gas] / p.rho_bar_gas
    A = p.by_id("entropy")[gas] / p.A0[gas] - 1
    # physically expanding along x where b cos(ks)/(1 - b cos(ks)) < 1, i.e. cos(ks) < 1/(2b);
    # keep a margin of about one kernel (|s| > 0.25 L; at 0.2 L dA/A reaches 0.65): no viscosity
    # there, entropy exactly conserved
    far = np.abs(s) > 0.25 * p.L
    assert np.cos(p.k * s[far]).max() < 1 / (2 * b)
    assert np.abs(A[far]).max() == 0.0
    assert np.abs(rho[far] / dens[far] - 1).max() < 0.2  # measured 0.16 (SPH smoothing of the slope)
    # in the converging centre the constant-alpha viscosity heats the cold gas before any shock
    # (the known SPH pre-shock heating): the entropy there rises by orders of magnitude
    assert np.abs(A[np.abs(s) < 0.05 * p.L]).max() > 100
    # the SPH peak density overshoots Zel'dovich (measured 14.9 vs 5.3; not understood, see
    # docs/validation-cosmology.md); bound it so that a change shows up
    assert 2.0 * dens.max() < rho.max() < 3.5 * dens.max()
