"""The ALIP foot-placement baseline against hand-computed cases."""

import math

import numpy as np
import pytest

from stlc.loco.alip import AlipFootPlacement, alip_foothold, clip_foothold
from stlc.loco.lipm import G, Gait, periodic_touchdown_state
from stlc.loco.reduced_sim import ReducedState


def test_alip_at_the_end_of_the_step_by_hand():
    """With no time left (T_r = 0) the prediction is the current state, so
    x_c+ = (m H v_des - cosh(l T) m H v) / (m H l sinh(l T)) and the foot goes to x_c - x_c+."""
    g = Gait()
    l = math.sqrt(G / g.H)
    p = np.array([0.1, -0.12])
    v = np.array([0.7, 0.05])
    f = alip_foothold(p, v, 0.0, +1, g)
    xcp = (g.v_des - math.cosh(l * g.T) * 0.7) / (l * math.sinh(l * g.T))
    vy_des = 0.5 * g.width * l * math.tanh(l * g.T / 2)   # next stance is right: ends moving left (+y)
    ycp = (vy_des - math.cosh(l * g.T) * 0.05) / (l * math.sinh(l * g.T))
    assert f[0] == pytest.approx(0.1 - xcp, rel=1e-12)
    assert f[1] == pytest.approx(-0.12 - ycp, rel=1e-12)


def test_alip_prediction_uses_the_pendulum_flow():
    """Mid-step the end-of-step state is the LIPM flow over T_r: compare with a foothold computed
    at T_r = 0 from the state flowed forward by hand."""
    g = Gait()
    l = math.sqrt(G / g.H)
    p, v, Tr = np.array([-0.05, -0.1]), np.array([0.5, 0.2]), 0.17
    pe = np.cosh(l * Tr) * p + np.sinh(l * Tr) / l * v
    ve = l * np.sinh(l * Tr) * p + np.cosh(l * Tr) * v
    np.testing.assert_allclose(alip_foothold(p, v, Tr, 1, g), alip_foothold(pe, ve, 0.0, 1, g), rtol=1e-12)


def test_alip_on_the_periodic_orbit_takes_the_nominal_step():
    g = Gait()
    x0 = periodic_touchdown_state(g, +1)
    f = alip_foothold(x0[0:2], x0[2:4], g.T, +1, g)
    np.testing.assert_allclose(f, [-2 * x0[0], -g.width], atol=1e-12)


def test_alip_never_crosses_its_legs():
    g = Gait()
    # a strong inward (left) velocity on a left stance asks for a foothold left of the stance foot
    f = alip_foothold(np.array([0.0, -0.02]), np.array([0.5, 1.0]), 0.1, +1, g)
    assert f[1] > 0  # the unclipped law would cross
    c = clip_foothold(f, +1, g, allow_cross=False)
    assert c[1] == pytest.approx(-g.width_min)
    ctrl = AlipFootPlacement(g)
    st = ReducedState(p=np.array([0.0, -0.02]), v=np.array([0.5, 1.0]), s=np.array([-0.2, -0.3]), side=1,
                      t_step=0.25, foot=np.zeros(2))
    cmd = ctrl(st)
    assert -1 * cmd.foothold[1] >= g.width_min - 1e-12
    assert np.all(np.abs(cmd.u_knots) <= g.u_max + 1e-12)
    assert cmd.t_remaining == pytest.approx(g.T - 0.25)
