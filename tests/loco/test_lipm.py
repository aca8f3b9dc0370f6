"""The enhanced LIPM and its reset map against independently derived numbers."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from stlc.loco.lipm import (Gait, apex_of_gait, flow, flow_matrix, orbital_energy, periodic_touchdown_state,
                            reset)

W = 3.3445


def _ode(accel, u):
    def f(t, z):
        p, v = z[0:2], z[2:4]
        return np.concatenate([v, W**2 * p + np.asarray(accel), u])
    return f


@pytest.mark.parametrize("seed", range(5))
def test_flow_matches_scipy_ode_integration(seed):
    rng = np.random.default_rng(seed)
    x0 = rng.normal(0, 0.3, 6)
    u = rng.normal(0, 1.0, 2)
    accel = rng.normal(0, 3.0, 2)
    dt = float(rng.uniform(0.01, 0.5))
    sol = solve_ivp(_ode(accel, u), (0, dt), x0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(flow(x0, u, W, dt, accel=accel), sol.y[:, -1], rtol=1e-8, atol=1e-9)


def test_flow_matrix_is_the_axis_transition():
    # [p; v]+ = [[cosh, sinh/w], [w sinh, cosh]] [p; v], written out by hand for p = 0.1, v = 0.5
    dt = 0.2
    c, s = math.cosh(W * dt), math.sinh(W * dt)
    expect = np.array([c * 0.1 + s / W * 0.5, W * s * 0.1 + c * 0.5])
    np.testing.assert_allclose(flow_matrix(W, dt) @ [0.1, 0.5], expect, rtol=1e-14)
    x = flow([0.1, 0.0, 0.5, 0.0, 0.0, 0.0], [0.0, 0.0], W, dt)
    np.testing.assert_allclose(x[[0, 2]], expect, rtol=1e-14)


def test_reset_map_by_hand():
    # CoM 0.12 m ahead and 0.1 m right of the stance foot, swing foot 0.3 ahead and 0.28 right:
    # relative to the new foot the CoM is at (0.12 - 0.3, -0.1 + 0.28); the old stance foot is at -s.
    x = np.array([0.12, -0.1, 0.6, 0.2, 0.3, -0.28])
    np.testing.assert_allclose(reset(x), [-0.18, 0.18, 0.6, 0.2, -0.3, 0.28], atol=1e-15)


def test_orbital_energy_is_invariant_along_the_unforced_flow():
    x = np.array([-0.1, 0.13, 0.55, -0.2, 0.0, 0.0])
    e0 = orbital_energy(x[0:2], x[2:4], W)
    for dt in (0.05, 0.2, 0.4):
        y = flow(x, [0.0, 0.0], W, dt)
        np.testing.assert_allclose(orbital_energy(y[0:2], y[2:4], W), e0, rtol=1e-12, atol=1e-12)


def test_one_definition_serves_numpy_and_casadi():
    ca = pytest.importorskip("casadi")
    X = ca.SX.sym("x", 6)
    U = ca.SX.sym("u", 2)
    T = ca.SX.sym("T")
    f = ca.Function("f", [X, U, T], [flow(X, U, W, T, accel=(0.4, -0.2))])
    r = ca.Function("r", [X], [reset(X)])
    x = np.array([0.05, -0.12, 0.5, 0.3, -0.2, 0.25])
    u = np.array([1.5, -0.5])
    np.testing.assert_allclose(np.asarray(f(x, u, 0.07)).ravel(), flow(x, u, W, 0.07, accel=(0.4, -0.2)), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(r(x)).ravel(), reset(x), rtol=1e-15)


def test_nominal_gait_is_periodic():
    """One nominal step (swing foot carried straight to the next foothold) then a reset gives the
    mirror image of the initial state: the same sagittal state and the lateral one negated."""
    g = Gait()
    x0 = periodic_touchdown_state(g, +1)
    v_apex, d_apex = apex_of_gait(g)
    # the swing foot starts one step behind; the next foothold is one step (2 x_sw) ahead
    target = np.array([2 * -x0[0], -g.width])
    u = (target - x0[4:6]) / g.T
    x1 = reset(flow(x0, u, g.w, g.T))
    np.testing.assert_allclose(x1[[0, 2, 4]], x0[[0, 2, 4]], atol=1e-12)
    np.testing.assert_allclose(x1[[1, 3, 5]], -x0[[1, 3, 5]], atol=1e-12)
    # apex values: sigma_x = v_apex^2, sigma_y = -w^2 d_apex^2 (brief section 2)
    assert orbital_energy(x0[0], x0[2], g.w) == pytest.approx(v_apex**2, rel=1e-12)
    assert orbital_energy(x0[1], x0[3], g.w) == pytest.approx(-(g.w * d_apex) ** 2, rel=1e-12)
