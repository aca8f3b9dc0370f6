"""Closed-form first and second derivatives of the leg-clearance MLP, and the casadi Function that
hands them to an NLP (:func:`clearance_functions`), so that an optimiser's exact Hessian costs one
6 x 6 block per checked point instead of one pass through the network per optimisation variable.

The network (:mod:`stlc.collision.model`), with the input normalisation folded into the first layer
(A = W1 diag(1/scale), b = b1 - A mean)::

    a1 = A x + b,   h1 = tanh(a1),   c1 = 1 - h1^2
    a2 = W2 h1 + b2, h2 = tanh(a2),  c2 = 1 - h2^2
    y  = w3 . h2 + b3

Gradient (reverse mode written out): g2 = w3 * c2, g1 = c1 * (W2^T g2), dy/dx = A^T g1.

Hessian: with tanh' = 1 - tanh^2 and tanh'' = -2 tanh (1 - tanh^2), differentiating g1 and g2 once
more gives two symmetric 6 x 6 terms::

    d2y/dx2 = A^T diag(-2 h1 * g1) A + M^T diag(-2 h2 * g2) M,    M = W2 diag(c1) A   (32 x 6)

(the first from the curvature of the first layer's tanh, the second from the second layer's, whose
input a2 moves with da2/dx = M). One point costs ~15 k floating-point operations (M dominates:
32 x 32 x 6), against ~43 k for casadi's forward-over-reverse on the same 6 inputs.

Why the NLP needs it: the constraint of checked point i is h(x_i(z)) with x_i(z) the 6-vector
query built from the decision variables z (33 of them). By the chain rule

    d/dz h(x_i(z))      = dh/dx(x_i) J_i                       (J_i = dx_i/dz, 6 x 33)
    d2/dz2 h(x_i(z))    = J_i^T [d2h/dx2(x_i)] J_i + sum_m dh/dx_m(x_i) d2 x_{i,m}/dz2

Differentiating the composed graph as a whole (what casadi does with the network inlined, or called
with its automatic derivatives) pushes every one of the 33 seed directions through the network at
each point; here the network is differentiated once per point, with respect to its own 6 inputs, and
the directions only meet the 6 x 6 block. :func:`clearance_functions` declares exactly this: the
Function ``leg_clearance`` (value only) has as its Jacobian ``jac_leg_clearance`` (the closed-form
gradient), whose Jacobian is ``jac_jac_leg_clearance`` (the closed-form Hessian; casadi's naming), and it tells casadi to
propagate every forward or reverse direction through those Jacobians (``jac_penalty`` 0, its own
forward/reverse modes disabled). Used in an MX graph (``Function.map`` over the points), casadi's
automatic Hessian of the NLP then assembles J_i^T H_i J_i and the second term exactly.

Cost in the compiled NLP (gcc -O1, straight-line SX code, 60 points): :func:`clearance_hessian_function`
gives the block of the inputs that move with z only (the MPC's queries move in 4 of them, 5 in the
current step: M is then 32 x 32 x 4 or 5, and 10 or 15 symmetric entries instead of 36; 21.5 k or
25.4 k SX instructions instead of 29.4 k): nlp_hess_l runs in ~0.85 of its former time (bench/mpc.py,
2026-12-17), the same values to ~1e-14.
Measured and not taken: the same closed forms as casadi MX matrix operations (one 6 x 60 batch, or
``Function.map`` over a per-point MX function) run ~1.3x slower than the SX code (casadi_mtimes_dense
accumulates each entry in memory, a latency-bound chain at -O1, and every MX node has its own
loop); a hand-written C loop kernel (casadi ``Function.jit``) was only ~1.15x faster in a probe; tanh as
1 - 2 / (1 + exp(2 v)) (2.4x cheaper than libm's, within 4e-16; nlp_g and nlp_jac_g ~0.75x)
changes IPOPT's path on hard solves enough to matter (a 56-iteration solve from an infeasible start,
tests/loco/test_collision_mpc.py, took > 60), so libm's tanh stays.
"""
from __future__ import annotations

import numpy as np

from .model import N_INPUTS, load_weights

__all__ = ["clearance_derivatives_casadi", "clearance_functions", "clearance_hessian_function",
           "clearance_hessian_numpy", "folded_layers"]


def folded_layers(weights=None):
    """(A, b, W2, b2, w3, b3): the network with the normalisation folded into the first layer."""
    w = weights or load_weights()
    A = np.asarray(w["W1"], float) / np.asarray(w["scale"], float)[None, :]
    b = np.asarray(w["b1"], float) - A @ np.asarray(w["mean"], float)
    return A, b, np.asarray(w["W2"], float), np.asarray(w["b2"], float), np.asarray(w["W3"], float)[0], float(w["b3"][0])


def clearance_hessian_numpy(x, weights=None):
    """d2 clearance / dx2 by the closed form of the module docstring: (6, 6) for x of shape (6,),
    (n, 6, 6) for (n, 6)."""
    A, b, W2, b2, w3, _ = folded_layers(weights)
    x = np.asarray(x, dtype=float)
    h1 = np.tanh(x @ A.T + b)
    c1 = 1 - h1 ** 2
    h2 = np.tanh(h1 @ W2.T + b2)
    g2 = w3 * (1 - h2 ** 2)
    g1 = c1 * (g2 @ W2)
    e1, e2 = -2 * h1 * g1, -2 * h2 * g2
    M = np.einsum("kj,...j,jm->...km", W2, c1, A)
    return np.einsum("...k,km,kn->...mn", e1, A, A) + np.einsum("...k,...km,...kn->...mn", e2, M, M)


def clearance_derivatives_casadi(x, weights=None, active=None):
    """(y, dy/dx (6 x 1), d2y/dx2) of the network at a casadi 6-vector ``x``, closed form.

    ``active``: the inputs the Hessian is wanted for (default all 6): it is the a x a block
    d2y/dx_active2 (a = len(active)), which costs M = W2 diag(c1) A[:, active] (32 x 32 x a) and
    a(a+1)/2 entries of each term, each computed once and mirrored. An NLP needs no more: its
    queries' constant inputs (the pelvis height; the swing height of a later step) have zero
    columns in J_i, so the other entries of J_i^T H_i J_i are multiplied by exact zeros."""
    import casadi as ca

    A, b, W2, b2, w3, b3 = folded_layers(weights)
    active = list(range(N_INPUTS)) if active is None else list(active)
    na = len(active)
    h1 = ca.tanh(ca.mtimes(ca.DM(A), x) + b)
    c1 = 1 - h1 ** 2
    h2 = ca.tanh(ca.mtimes(ca.DM(W2), h1) + b2)
    y = ca.dot(ca.DM(w3), h2) + b3
    g2 = ca.DM(w3) * (1 - h2 ** 2)
    g1 = c1 * ca.mtimes(ca.DM(W2.T), g2)
    grad = ca.mtimes(ca.DM(A.T), g1)
    e1, e2 = -2 * h1 * g1, -2 * h2 * g2
    Aa = ca.DM(A[:, active])
    L = ca.repmat(c1, 1, na) * Aa                 # diag(c1) A_active, 32 x a
    M = ca.mtimes(ca.DM(W2), L)                   # 32 x a
    E1A, E2M = ca.repmat(e1, 1, na) * Aa, ca.repmat(e2, 1, na) * M
    hess = ca.SX(na, na) if isinstance(x, ca.SX) else ca.MX(na, na)
    for m in range(na):
        for p in range(m, na):
            hess[m, p] = ca.dot(Aa[:, m], E1A[:, p]) + ca.dot(M[:, m], E2M[:, p])
            if p != m:
                hess[p, m] = hess[m, p]
    return y, grad, hess


def clearance_functions(weights=None):
    """(value, gradient, hessian): casadi Functions of the 6-vector query x, never inlined (one copy
    of each in generated C however often they are called):

    * ``leg_clearance(x) -> y``, whose Jacobian and Jacobian's Jacobian are declared as the closed
      forms (casadi's own differentiation of it, anywhere, is exact and costs one 6 x 6 block);
    * ``leg_clearance_gradient(x) -> (y, dy/dx)`` (1, 6 x 1);
    * ``leg_clearance_hessian(x) -> (y, dy/dx, d2y/dx2)`` (1, 6 x 1, 6 x 6).
    """
    import casadi as ca

    x = ca.SX.sym("x", N_INPUTS)
    y, grad, hess = clearance_derivatives_casadi(x, weights)
    out = ca.SX.sym("out", 1)
    jac_out = ca.SX.sym("jac_out", 1, N_INPUTS)
    keep = {"never_inline": True}
    # every direction through the (6-wide) Jacobians: cheaper than the network's own AD at any count
    via_jacobian = dict(keep, jac_penalty=0, enable_forward=False, enable_reverse=False, enable_fd=False)
    # casadi's naming: the Jacobian of f is jac_f (inputs: f's inputs and outputs); d(dy/dx)/dy = 0
    jac_jac = ca.Function("jac_jac_leg_clearance", [x, out, jac_out], [hess, ca.SX(N_INPUTS, 1)], keep)
    jac = ca.Function("jac_leg_clearance", [x, out], [grad.T], dict(via_jacobian, custom_jacobian=jac_jac))
    value = ca.Function("leg_clearance", [x], [y], dict(via_jacobian, custom_jacobian=jac))
    gradient = ca.Function("leg_clearance_gradient", [x], [y, grad], keep)
    hessian = ca.Function("leg_clearance_hessian", [x], [y, grad, hess], keep)
    return value, gradient, hessian


def clearance_hessian_function(active, weights=None):
    """``leg_clearance_hessian_<active>(x) -> (y, dy/dx, d2y/dx2 of the inputs `active`)`` (1,
    6 x 1, a x a): the Hessian block an NLP point needs whose other inputs do not move with the
    decision variables (:func:`clearance_derivatives_casadi`); never inlined."""
    import casadi as ca

    x = ca.SX.sym("x", N_INPUTS)
    y, grad, hess = clearance_derivatives_casadi(x, weights, active)
    name = "leg_clearance_hessian_" + "".join(str(int(m)) for m in active)
    return ca.Function(name, [x], [y, grad, hess], {"never_inline": True})
