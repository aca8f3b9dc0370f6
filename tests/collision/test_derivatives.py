"""The closed-form derivatives of the leg-clearance MLP (stlc.collision.derivatives) against torch's and
casadi's automatic differentiation, and the structured NLP derivatives (stlc.collision.swing) against
casadi's own on the same problem with the network inlined. No Cassie model needed."""
import casadi as ca
import numpy as np
import pytest
import torch

from stlc.collision.derivatives import (
    clearance_derivatives_casadi,
    clearance_functions,
    clearance_hessian_numpy,
)
from stlc.collision.model import (
    clearance_casadi,
    clearance_grad_numpy,
    clearance_numpy,
    clearance_torch,
)
from stlc.collision.swing import soft_min, structured_derivatives


def _queries(n=8, seed=5):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-0.6, -0.6, 0, -0.4, -0.4, 0.85]), np.array([0.6, 0.25, 0.15, 0.4, 0.2, 1.1])
    return lo + (hi - lo) * rng.random((n, 6))


def test_closed_form_hessian_matches_torch_and_casadi_autodiff(weights):
    x = _queries()
    H = clearance_hessian_numpy(x, weights)
    assert H.shape == (len(x), 6, 6)
    np.testing.assert_allclose(H, np.swapaxes(H, 1, 2), atol=1e-12)
    s = ca.SX.sym("x", 6)
    ad = ca.Function("ad", [s], [ca.hessian(clearance_casadi(s, weights), s)[0]])
    for xi, Hi in zip(x, H):
        t = torch.autograd.functional.hessian(lambda v: clearance_torch(v, weights), torch.tensor(xi))
        np.testing.assert_allclose(Hi, t.numpy(), rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(Hi, np.asarray(ad(xi)), rtol=1e-9, atol=1e-10)
    y, g, Hc = ca.Function("cf", [s], [*clearance_derivatives_casadi(s, weights)])(x[0])
    assert float(y) == pytest.approx(float(clearance_numpy(x[0], weights)), abs=1e-12)
    np.testing.assert_allclose(np.asarray(g).ravel(), clearance_grad_numpy(x[0], weights), atol=1e-12)
    np.testing.assert_allclose(np.asarray(Hc), H[0], atol=1e-12)


def test_the_value_function_differentiates_to_the_closed_forms(weights):
    """casadi's differentiation of ``leg_clearance`` (SX and MX) goes through the declared Jacobians."""
    value, gradient, hessian = clearance_functions(weights)
    x0 = _queries(1, seed=9)[0]
    for sym in (ca.SX, ca.MX):
        s = sym.sym("x", 6)
        f = ca.Function("f", [s], [value(s), ca.gradient(value(s), s), ca.hessian(value(s), s)[0]])
        y, g, H = f(x0)
        assert float(y) == pytest.approx(float(clearance_numpy(x0, weights)), abs=1e-12)
        np.testing.assert_allclose(np.asarray(g).ravel(), clearance_grad_numpy(x0, weights), atol=1e-12)
        np.testing.assert_allclose(np.asarray(H), clearance_hessian_numpy(x0, weights), atol=1e-10)
    y2, g2, H2 = hessian(x0)
    y1, g1 = gradient(x0)
    assert float(y1) == float(y2) == pytest.approx(float(clearance_numpy(x0, weights)), abs=1e-12)
    np.testing.assert_allclose(np.asarray(g1).ravel(), np.asarray(g2).ravel(), atol=0)
    np.testing.assert_allclose(np.asarray(H2), clearance_hessian_numpy(x0, weights), atol=1e-12)


def _small_nlp():
    """4 variables, 2 parameters, three queries nonlinear in them (as the LIPM flow makes them), an
    objective, and rows: two ordinary ones and two clearance rows (``None``), one of one point and one
    the soft-min of two (kappa soft enough that both points weigh in)."""
    z = ca.SX.sym("z", 4)
    P = ca.SX.sym("P", 2)
    q1 = ca.vertcat(ca.sin(z[0]) * P[0], z[1] * z[2], 0.05 + 0.1 * z[3] ** 2, ca.cosh(z[0]) - 1, -z[2], 0.95 + P[1])
    q2 = ca.vertcat(z[3] * z[0], ca.exp(-z[1]) - 0.8, 0.02 * z[2], 0.1 * z[1], z[0] * z[3] * P[0], 1.0)
    q3 = ca.vertcat(0.1 * z[2], -0.1 + 0.2 * z[0] * z[1], 0.05, 0.0, 0.1 * ca.sin(z[3]), 1.0)
    f = ca.sumsqr(z) + ca.sin(z[0] * z[1])
    rows = [z[0] * z[3], None, ca.cos(z[2]), None]
    return z, P, (q1, q2, q3), f, rows, 30.0


def test_structured_nlp_derivatives_equal_casadis_on_the_inlined_network(weights):
    """A small NLP: 4 variables, queries nonlinear in them (as the LIPM flow makes them), two clearance
    rows between ordinary rows, one of one point and one the soft-min of two. The assembled Jacobian
    and Hessian of the Lagrangian equal casadi's automatic ones with the network inlined."""
    z, P, (q1, q2, q3), f, rows, kappa = _small_nlp()
    g, jac_g, hess_lag = structured_derivatives(z, P, f, rows, [[q1], [q2, q3]], kappa, weights)
    h = [clearance_casadi(q, weights) for q in (q1, q2, q3)]
    ref_g = ca.vertcat(rows[0], h[0], rows[2], -ca.log(ca.exp(-kappa * h[1]) + ca.exp(-kappa * h[2])) / kappa)
    ref = ca.nlpsol("ref", "ipopt", {"x": z, "p": P, "f": f, "g": ref_g})
    g_fn = ca.Function("g", [z, P], [g])
    rng = np.random.default_rng(2)
    for _ in range(3):
        zv, pv = rng.normal(size=4) * 0.4, np.array([0.7, 0.05])
        lam_f, lam_g = 0.8, rng.normal(size=4)
        gv, jv = jac_g(zv, pv)
        rg, rj = ref.get_function("nlp_jac_g")(zv, pv)
        np.testing.assert_allclose(np.asarray(gv), np.asarray(rg), atol=1e-12)
        np.testing.assert_allclose(np.asarray(g_fn(zv, pv)), np.asarray(rg), atol=1e-12)
        np.testing.assert_allclose(np.asarray(ca.densify(jv)), np.asarray(ca.densify(rj)), atol=1e-10)
        hv = np.asarray(ca.densify(hess_lag(zv, pv, lam_f, lam_g)))
        rh = np.asarray(ca.densify(ref.get_function("nlp_hess_l")(zv, pv, lam_f, lam_g)))
        np.testing.assert_allclose(hv, rh, atol=1e-9)
        assert np.allclose(np.tril(hv, -1), 0)   # IPOPT's upper triangle
    with pytest.raises(ValueError, match="groups"):
        structured_derivatives(z, P, f, rows, [[q1]], kappa, weights)


def test_gauss_newton_hessian_is_the_frozen_linearisation(weights):
    """``curvature=False`` (MpcConfig.clearance_hessian = "gauss-newton"): the same rows and Jacobian,
    and as Hessian casadi's own Hessian of the Lagrangian in which each clearance row is replaced by
    sum_k w_k G_k . x_k(z), its soft-min weights w_k and the network's gradients G_k frozen at the
    point (numbers from the numpy network): the queries' curvature only."""
    z, P, (q1, q2, q3), f, rows, kappa = _small_nlp()
    groups = [[q1], [q2, q3]]
    _, exact_jac, _ = structured_derivatives(z, P, f, rows, groups, kappa, weights)
    g, jac_g, hess_lag = structured_derivatives(z, P, f, rows, groups, kappa, weights, curvature=False)
    at = ca.Function("queries", [z, P], [q1, q2, q3])
    rng = np.random.default_rng(4)
    for _ in range(3):
        zv, pv = rng.normal(size=4) * 0.4, np.array([0.7, 0.05])
        lam_f, lam_g = 0.8, rng.normal(size=4)
        xs = [np.asarray(x).ravel() for x in at(zv, pv)]
        h = np.array([float(clearance_numpy(x, weights)) for x in xs])
        G = [np.asarray(clearance_grad_numpy(x, weights)).ravel() for x in xs]
        e = np.exp(-kappa * (h[1:] - h[1]))
        w = [1.0, *(e / e.sum())]
        frozen = [rows[0], ca.dot(ca.DM(G[0]), q1), rows[2],
                  w[1] * ca.dot(ca.DM(G[1]), q2) + w[2] * ca.dot(ca.DM(G[2]), q3)]
        lagrangian = lam_f * f + ca.dot(ca.DM(lam_g), ca.vertcat(*frozen))
        ref = ca.Function("ref", [z, P], [ca.hessian(lagrangian, z)[0]])(zv, pv)
        hv = np.asarray(ca.densify(hess_lag(zv, pv, lam_f, lam_g)))
        np.testing.assert_allclose(hv, np.triu(np.asarray(ref)), atol=1e-10)
        for got, want in zip(jac_g(zv, pv), exact_jac(zv, pv)):
            np.testing.assert_allclose(np.asarray(ca.densify(got)), np.asarray(ca.densify(want)), atol=0)


def test_soft_min_is_a_conservative_minimum():
    v = np.array([0.05, 0.02, 0.3, 0.021])
    s = float(soft_min([ca.DM(x) for x in v], 400.0))
    assert v.min() - np.log(len(v)) / 400.0 <= s <= v.min()
    assert float(soft_min([ca.DM(0.07)], 400.0)) == 0.07
