"""The cheaper evaluation of the learned clearance in the NLP (stlc.collision.derivatives: the Hessian
block of the moving inputs only; stlc.collision.swing: one such block per point) against
the full closed forms in numpy: values, constraint Jacobian and Hessian of the Lagrangian assembled
by hand from the full 6 x 6 blocks (a second implementation of the chain rule in
structured_derivatives' docstring) on random inputs."""
import casadi as ca
import numpy as np
import pytest

from stlc.collision.derivatives import (
    clearance_hessian_function,
    clearance_hessian_numpy,
)
from stlc.collision.model import clearance_grad_numpy, clearance_numpy
from stlc.collision.swing import structured_derivatives


@pytest.mark.parametrize("active", [(0, 1, 2, 3, 4, 5), (0, 1, 3, 4), (0, 1, 2, 3, 4), (2,)])
def test_hessian_block_is_the_full_closed_forms_block(weights, active):
    x = np.random.default_rng(8).uniform([-0.6, -0.6, 0, -0.4, -0.4, 0.85], [0.6, 0.25, 0.15, 0.4, 0.2, 1.1],
                                          (5, 6))
    f = clearance_hessian_function(active, weights)
    for xi, Hi in zip(x, clearance_hessian_numpy(x, weights)):
        y, g, H = f(xi)
        assert H.shape == (len(active), len(active))
        assert float(y) == pytest.approx(float(clearance_numpy(xi, weights)), abs=1e-13)
        np.testing.assert_allclose(np.asarray(g).ravel(), clearance_grad_numpy(xi, weights), atol=1e-12)
        np.testing.assert_allclose(np.asarray(H), Hi[np.ix_(active, active)], atol=1e-11)


def _reference(z, P, f, rows, groups, kappa, weights, zv, pv, lam_f, lam_g):
    """(g, dg/dz, d2/dz2 (lam_f f + lam_g . g)) by the chain rule with the full numpy 6 x 6 blocks;
    casadi only differentiates the queries x_k(z) and the ordinary rows, numerically evaluated."""
    num = lambda e: np.asarray(ca.densify(ca.Function("e", [z, P], [e])(zv, pv)))
    nz = z.shape[0]
    g, jac, hess = [], [], lam_f * num(ca.hessian(f, z)[0])
    it = iter(groups)
    for r, e in enumerate(rows):
        if e is not None:
            g.append(num(e).item())
            jac.append(num(ca.jacobian(e, z)).ravel())
            hess = hess + lam_g[r] * num(ca.hessian(e, z)[0])
            continue
        qs = next(it)
        xs = [num(q).ravel() for q in qs]
        h = np.array([float(clearance_numpy(x, weights)) for x in xs])
        w = np.exp(-kappa * (h - h.min()))
        w /= w.sum()
        g.append(-np.log(np.exp(-kappa * h).sum()) / kappa)
        Js = [num(ca.jacobian(q, z)) for q in qs]
        dh = [clearance_grad_numpy(x, weights) for x in xs]
        v = [J.T @ d for J, d in zip(Js, dh)]
        jac.append(sum(wk * vk for wk, vk in zip(w, v)))
        row = np.zeros((nz, nz))
        for q, x, J, d, wk, vk in zip(qs, xs, Js, dh, w, v):
            query_curv = sum(d[m] * num(ca.hessian(q[m], z)[0]) for m in range(6))
            row += wk * (J.T @ clearance_hessian_numpy(x, weights) @ J + query_curv) - kappa * wk * np.outer(vk, vk)
        mean = sum(wk * vk for wk, vk in zip(w, v))
        row += kappa * np.outer(mean, mean)
        hess = hess + lam_g[r] * row
    return np.array(g), np.array(jac), np.triu(hess)


def test_structured_derivatives_equal_the_full_closed_forms(weights):
    """Queries whose inputs move with z in different sets (a constant input, one that moves with the
    parameters only, all six), rows of one, two and three points: values, Jacobian and Hessian of the
    Lagrangian equal the reference at random points and multipliers."""
    z = ca.SX.sym("z", 5)
    P = ca.SX.sym("P", 2)
    q1 = ca.vertcat(z[0] + 0.1 * z[1], -z[1] * z[4], 0.07, ca.sin(z[2]), 0.3 * z[3] ** 2, 0.9 + P[0])
    q2 = ca.vertcat(z[0] * z[3], ca.exp(-z[1]) - 0.8, 0.02 * z[2] ** 2, 0.1 * z[1], z[4] * P[1], 1.0 + 0.05 * z[0])
    q3 = ca.vertcat(0.2, 0.1 * z[2], P[1] ** 2, -0.1, 0.0, 0.95)
    q4 = ca.vertcat(0.3 * z[4], -0.2 + z[0] * z[2], 0.04 * P[0], 0.1 * z[3], -0.1 * z[1], 0.92)
    f = ca.sumsqr(z) + ca.cos(z[0] * z[4])
    rows = [None, z[1] * z[2], None, ca.sin(z[3]), None]
    groups = [[q1], [q2, q3], [q4, q1, q3]]
    kappa = 25.0
    g, jac_g, hess_lag = structured_derivatives(z, P, f, rows, groups, kappa, weights)
    g_fn = ca.Function("g", [z, P], [g])
    rng = np.random.default_rng(11)
    for _ in range(3):
        zv, pv = rng.normal(size=5) * 0.3, np.array([0.4, -0.3]) + 0.1 * rng.normal(size=2)
        lam_f, lam_g = rng.random(), rng.normal(size=len(rows))
        rg, rj, rh = _reference(z, P, f, rows, groups, kappa, weights, zv, pv, lam_f, lam_g)
        gv, jv = jac_g(zv, pv)
        np.testing.assert_allclose(np.asarray(gv).ravel(), rg, atol=1e-12)
        np.testing.assert_allclose(np.asarray(g_fn(zv, pv)).ravel(), rg, atol=1e-12)
        np.testing.assert_allclose(np.asarray(ca.densify(jv)), rj, atol=1e-11)
        np.testing.assert_allclose(np.asarray(ca.densify(hess_lag(zv, pv, lam_f, lam_g))), rh, atol=1e-9, rtol=1e-10)
