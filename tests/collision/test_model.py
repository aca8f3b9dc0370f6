"""The leg-clearance MLP: numpy / casadi / torch agree (values and gradients, float64), the loss is
asymmetric, and the spec extern works with the numpy and casadi backends. No Cassie model needed."""
import os

import casadi as ca
import numpy as np
import pytest
import torch

import stlc
from stlc.collision.model import (WEIGHTS_PATH, asymmetric_loss, clearance_casadi, clearance_grad_numpy,
                                  clearance_numpy, clearance_torch, init_weights, leg_clearance_casadi,
                                  leg_clearance_numpy, load_weights, register_leg_clearance)

SPEC = os.path.join(os.path.dirname(__file__), "..", "..", "specs", "loco", "collision.stl")


def _queries(n=64, seed=3):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-0.6, -0.6, 0, -0.4, -0.4, 0.85]), np.array([0.6, 0.25, 0.15, 0.4, 0.2, 1.1])
    return lo + (hi - lo) * rng.random((n, 6))


@pytest.fixture(params=["shipped", "random"])
def weights(request):
    if request.param == "shipped":
        if not os.path.exists(WEIGHTS_PATH):
            pytest.skip("no shipped weights (run stlc collision train)")
        return load_weights()
    w = init_weights((16, 8), seed=7, mean=np.full(6, 0.1), scale=np.full(6, 0.3))
    w["b1"] = np.random.default_rng(1).normal(size=16)
    return w


def test_shipped_weights_exist_and_are_small():
    assert os.path.exists(WEIGHTS_PATH)
    assert os.path.getsize(WEIGHTS_PATH) < 100_000


def test_three_evaluations_agree(weights):
    x = _queries()
    ref = clearance_numpy(x, weights)
    gref = clearance_grad_numpy(x, weights)
    # casadi: SX symbol, exact jacobian
    s = ca.SX.sym("x", 6)
    e = leg_clearance_casadi(s, weights)
    f = ca.Function("f", [s], [e, ca.jacobian(e, s)])
    for xi, r, g in zip(x, ref, gref):
        v, j = f(xi)
        assert abs(float(v) - r) < 1e-10
        assert np.max(np.abs(np.array(j).ravel() - g)) < 1e-10
    # casadi MX and the batched (n, 6) form
    m = ca.MX.sym("x", 6)
    fm = ca.Function("fm", [m], [clearance_casadi(m, weights)])
    assert abs(float(fm(x[0])) - ref[0]) < 1e-10
    np.testing.assert_allclose(np.array(clearance_casadi(ca.DM(x), weights)).ravel(), ref, atol=1e-10, rtol=0)
    # torch float64 + autograd
    xt = torch.tensor(x, dtype=torch.float64, requires_grad=True)
    yt = clearance_torch(xt, weights)
    yt.sum().backward()
    np.testing.assert_allclose(yt.detach().numpy(), ref, atol=1e-10, rtol=0)
    np.testing.assert_allclose(xt.grad.numpy(), gref, atol=1e-10, rtol=0)
    # the analytic numpy gradient is the derivative of the numpy value (finite differences)
    h = 1e-6
    fd = np.stack([(clearance_numpy(x + h * np.eye(6)[k], weights) - clearance_numpy(x - h * np.eye(6)[k], weights))
                   / (2 * h) for k in range(6)], axis=1)
    np.testing.assert_allclose(fd, gref, atol=1e-7)


def test_casadi_hessian_is_exact_and_continuous(weights):
    s = ca.SX.sym("x", 6)
    e = leg_clearance_casadi(s, weights)
    H = ca.Function("H", [s], [ca.hessian(e, s)[0]])
    x = _queries(4)
    for xi in x:
        Hv = np.array(H(xi))
        assert np.all(np.isfinite(Hv)) and np.allclose(Hv, Hv.T, atol=1e-12)


def test_asymmetric_loss_is_asymmetric():
    y = np.zeros(4)
    over = asymmetric_loss(y + 0.1, y)
    under = asymmetric_loss(y - 0.1, y)
    assert over > 10 * under > 0
    t = torch.zeros(3, dtype=torch.float64)
    assert asymmetric_loss(t + 0.1, t).item() == pytest.approx(20 * asymmetric_loss(t - 0.1, t).item())


def test_stance_mirroring():
    x = _queries(8)
    left = leg_clearance_numpy(*x.T, np.ones(8))
    right = leg_clearance_numpy(x[:, 0], -x[:, 1], x[:, 2], x[:, 3], -x[:, 4], x[:, 5], -np.ones(8))
    np.testing.assert_allclose(left, right, atol=1e-14)


def _trace(n=12, seed=0):
    rng = np.random.default_rng(seed)
    stance = np.where(np.arange(n) < n // 2, 1.0, -1.0)
    foot_x, foot_y = rng.uniform(0, 1, n), stance * 0.1
    tr = {"foot_x": foot_x, "foot_y": foot_y, "stance": stance,
          "swing_x": foot_x + rng.uniform(-0.3, 0.3, n), "swing_y": foot_y - stance * rng.uniform(-0.1, 0.4, n),
          "swing_z": rng.uniform(0, 0.1, n), "com_x": foot_x + rng.uniform(-0.1, 0.1, n),
          "com_y": foot_y - stance * 0.1, "pelvis_z": np.full(n, 1.0)}
    for s in ("com_vx", "com_vy", "t_step", "keyframe", "sigma_x", "sigma_y"):
        tr[s] = np.zeros(n)
    return tr


def test_spec_numpy_and_casadi_agree():
    doc = stlc.load(SPEC)
    register_leg_clearance(doc)
    tr = _trace()
    rho_np = doc.robustness("no_leg_contact", tr, dt=0.05)
    rho_ca = doc.robustness("no_leg_contact", {k: ca.DM(v) for k, v in tr.items()}, dt=0.05, backend="casadi")
    np.testing.assert_allclose(np.array(ca.DM(rho_ca)).ravel(), np.asarray(rho_np).ravel(), atol=1e-10)
    # the robustness at sample 0 of `always`: the worst clearance (the verdict, no_leg_contact), and the
    # worst clearance minus the plan's margin (clear_with_margin)
    c = leg_clearance_numpy(tr["swing_x"] - tr["foot_x"], tr["swing_y"] - tr["foot_y"], tr["swing_z"],
                            tr["com_x"] - tr["foot_x"], tr["com_y"] - tr["foot_y"], tr["pelvis_z"], tr["stance"])
    assert np.asarray(rho_np).ravel()[0] == pytest.approx(c.min(), abs=1e-12)
    margin = np.asarray(doc.robustness("clear_with_margin", tr, dt=0.05)).ravel()[0]
    assert margin == pytest.approx(c.min() - 0.02, abs=1e-12)


def test_spec_casadi_symbolic_gradient():
    doc = stlc.load(SPEC)
    register_leg_clearance(doc)
    tr = _trace(6)
    sym = ca.SX.sym("sx", 6)
    sig = {k: ca.DM(v) for k, v in tr.items()}
    sig["swing_x"] = sym
    rho = doc.robustness("no_leg_contact", sig, dt=0.05, backend="casadi")
    r0 = ca.DM(rho).shape if isinstance(rho, ca.DM) else rho.shape
    assert r0[0] >= 1
    J = ca.Function("J", [sym], [ca.jacobian(rho[0], sym)])(tr["swing_x"])
    assert np.all(np.isfinite(np.array(J)))
