"""The learned leg clearance as constraints of the STL-MPC's NLP (``MpcConfig.collision = "mlp"``):
where along a swing it is checked, the query of a checked point, and the NLP graph that calls the
network with its closed-form derivatives (:func:`structured_derivatives`).

Checked points (:func:`interval_fractions`): on each knot interval, ``points`` equally spaced interior
points and the interval's end knot. The swing foot moves with a constant velocity on an interval, so
the points lie exactly on its planned path.

Coverage between checked points (the margin argument): let the clearance's slope along the swing path
be at most L (its gradient's norm near the boundary, ``stlc collision train`` reports it). Two
neighbouring checked points a distance d apart with clearances >= c_min bound every point between
them, at t from the first: c >= max(c_a - L t, c_b - L (d - t)) >= c_min - L d / 2. So the true
clearance of the whole path stays > 0 when d <= 2 c_min / L. With c_min = 0.02 m and L ~ 1.04 that is
d <= 3.8 cm. The checked points of an interval are 1/(points + 1) of it apart, so the default
``points`` = 3 (``MpcConfig.collision_points``) covers intervals of up to 4 x 3.8 = 15 cm of travel
(4 would cover 19 cm; the nominal gait's swing moves ~12 cm per interval; 3 points made a tick ~30 %
cheaper, bench/README.md). It is not a bound on every plan: the speed limit allows up to
u_max T_max / N = 25 cm per axis on an interval, and such a fast interval is covered only near its
checked points; the tests check the executed swing densely.
"""
from __future__ import annotations

__all__ = ["clearance_inputs", "interval_fractions", "leg_clearance_function", "structured_derivatives", "swing_height"]


def interval_fractions(points: int) -> tuple:
    """Where the clearance is checked on one knot interval, as fractions of it: ``points`` equally
    spaced interior points and the interval's end (the next knot): (1/(M+1), ..., M/(M+1), 1)."""
    return tuple((i + 1) / (points + 1) for i in range(points)) + (1.0,)


def swing_height(phase, height: float):
    """The swing foot's height above the floor at ``phase`` in [0, 1] of its step: 16 h s^2 (1 - s)^2
    (0 at lift-off and touchdown, ``height`` at mid-swing, the profile of the full-model swing)."""
    return 16.0 * height * phase ** 2 * (1 - phase) ** 2


def clearance_inputs(x_start, x_end, r, side, phase, gait, cfg):
    """The learned model's left-stance query (dx, dy, dz, px, py, pz) at fraction ``r`` of the knot
    interval from state ``x_start`` to ``x_end`` (stance-foot frame: CoM p = x[0:2], swing foot s = x[4:6]).
    The swing foot moves with a constant velocity on the interval, so its point is the exact linear
    interpolation; the CoM (a pendulum arc) is interpolated linearly too; a right stance (side = -1)
    mirrors y. numpy or casadi."""
    import casadi as ca

    sx = x_start[4] + r * (x_end[4] - x_start[4])
    sy = x_start[5] + r * (x_end[5] - x_start[5])
    px = x_start[0] + r * (x_end[0] - x_start[0])
    py = x_start[1] + r * (x_end[1] - x_start[1])
    return ca.vertcat(sx, side * sy, swing_height(phase, cfg.swing_height), px, side * py,
                      gait.H + gait.pelvis_offset)


def leg_clearance_function(weights=None):
    """The learned clearance as one casadi Function of the 6-vector query (never inlined; its
    derivatives are the closed forms: :func:`stlc.collision.derivatives.clearance_functions`)."""
    from .derivatives import clearance_functions

    return clearance_functions(weights)[0]


def soft_min(values, kappa: float):
    """-1/kappa log sum_k exp(-kappa v_k): smooth, and min_k v_k - log(n)/kappa <= it <= min_k v_k, so
    ``soft_min(v) >= c`` implies every v_k >= c (conservative by at most log(n)/kappa). casadi or numpy."""
    import casadi as ca

    if len(values) == 1:
        return values[0]
    return -ca.log(sum(ca.exp(-kappa * v) for v in values)) / kappa


def structured_derivatives(z, P, f, g_rows, groups, kappa: float, weights=None, curvature: bool = True):
    """The constraint vector with the network in the clearance rows, and the NLP's exact constraint
    Jacobian and Hessian of the Lagrangian assembled from the network's closed-form 6 x 6 blocks.

    ``z``, ``P``: the SX decision variables and parameters; ``f``: the SX objective; ``g_rows``: the
    constraint rows in order, SX expressions, ``None`` where a clearance row goes; ``groups``: for each
    ``None`` row, in order, the SX 6-vector queries x_k(z, P) it covers: the row is
    S(h(x_1), ..., h(x_n)) with S = :func:`soft_min` (``kappa``), one row per knot interval.
    Returns ``(g, jac_g, hess_lag)``: ``g`` the SX rows (the clearance rows call the network),
    ``jac_g``: (z, P) -> (g, dg/dz) and ``hess_lag``: (z, P, lam_f, lam_g) -> triu(d2/dz2 (lam_f f +
    lam_g . g)), with the signatures of casadi's ``nlp_jac_g`` / ``nlp_hess_l`` (IPOPT's ``jac_g`` /
    ``hess_lag`` options).

    Construction: write h_k = h(x_k(z)), the row's soft-min weights w_k = exp(-kappa h_k) / sum_j
    exp(-kappa h_j) (= dS/dh_k) and v_k = J_k^T dh/dx(x_k) (J_k = dx_k/dz). By the chain rule

        dS/dz   = sum_k w_k v_k
        d2S/dz2 = sum_k w_k [J_k^T H_k J_k + sum_m dh/dx_m(x_k) d2x_{k,m}/dz2]
                  - kappa [sum_k w_k v_k v_k^T - (sum_k w_k v_k)(sum_k w_k v_k)^T]

    (H_k = d2h/dx2(x_k): :mod:`stlc.collision.derivatives`). The first derivative and the queries'
    own curvature are casadi's SX differentiation of the placeholder row sum_k W_k G_k . x_k(z), W_k
    and G_k symbols standing for w_k and dh/dx(x_k), put in afterwards; the network's curvature and
    the soft-min's are added as the products above, times the row's multiplier. casadi never
    differentiates the network; it is evaluated once per point (value, value and gradient, or value,
    gradient and Hessian). H_k is only the block of the inputs that move with z (the rows of J_k
    that are not structurally zero; :func:`stlc.collision.derivatives.clearance_hessian_function`):
    the rest of J_k^T H_k J_k is multiplied by exact zeros.

    ``curvature=False`` leaves out the network's and the soft-min's curvature (the two terms added
    as products): a Gauss-Newton-like Hessian for the clearance rows, the queries' own curvature
    kept. IPOPT still converges to the same KKT points (the gradients are exact); measured on
    bench/mpc.py's walk: the Hessian evaluation 2.2 -> 0.8 ms, as many iterations on the capped
    quiet ticks, ~40 % more on uncapped solves (``MpcConfig.clearance_hessian``)."""
    import casadi as ca

    from .derivatives import clearance_functions, clearance_hessian_function

    value, gradient, _ = clearance_functions(weights)
    if len(groups) != sum(e is None for e in g_rows):
        raise ValueError(f"{sum(e is None for e in g_rows)} clearance rows but {len(groups)} query groups")
    queries = [q for grp in groups for q in grp]
    n = len(queries)
    G = ca.SX.sym("G", 6, n)
    W = ca.SX.sym("W", n)
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", len(g_rows))
    at, members, k0 = [], [], 0      # the row of each group and its query indices
    for r, e in enumerate(g_rows):
        if e is None:
            size = len(groups[len(at)])
            at.append(r)
            members.append(list(range(k0, k0 + size)))
            k0 += size
    row_of = dict(zip(at, members))

    def rows_with(term):
        """the rows, clearance row r built by ``term(its query indices)``"""
        return ca.vertcat(*[term(row_of[r]) if e is None else e for r, e in enumerate(g_rows)])

    g = rows_with(lambda ks: soft_min([value(queries[k]) for k in ks], kappa))
    g_lin = rows_with(lambda ks: sum(W[k] * ca.dot(G[:, k], queries[k]) for k in ks))
    jac_lin = ca.jacobian(g_lin, z)
    hess_lin = ca.hessian(lam_f * f + ca.dot(lam_g, g_lin), z)[0]

    def weights_of(vals):
        """the soft-min weights of every query (1 for a row of one point)"""
        w = [None] * n
        for ks in members:
            e = [ca.exp(-kappa * (vals[k] - vals[ks[0]])) for k in ks]    # shifted: the same weights
            for k, ek in zip(ks, e):
                w[k] = ek / sum(e) if len(ks) > 1 else 1.0
        return w

    def put_in(expr, vals, grads):
        return ca.substitute(expr, ca.vertcat(ca.vec(G), W),
                             ca.vertcat(ca.vec(ca.horzcat(*grads)), ca.vertcat(*weights_of(vals))))

    # jac_g: value and gradient once per point
    vg = [gradient(q) for q in queries]
    vals, grads = [v for v, _ in vg], [gk for _, gk in vg]
    jac = put_in(jac_lin, vals, grads)
    g_of_vals = rows_with(lambda ks: soft_min([vals[k] for k in ks], kappa))
    if not curvature:   # the linearised rows' Hessian, at the values and gradients of jac_g
        hess = put_in(hess_lin, vals, grads)
        return g, _jac_g(ca, z, P, g_of_vals, jac), _hess_lag(ca, z, P, lam_f, lam_g, hess)
    # hess_lag: value, gradient and Hessian block once per point, one Function per set of moving inputs
    Js = [ca.jacobian(q, z) for q in queries]
    active = [tuple(m for m in range(6) if J[m, :].nnz()) for J in Js]
    block = {a: clearance_hessian_function(a, weights) for a in sorted(set(active))}
    vgh = [block[a](q) for a, q in zip(active, queries)]
    vals, grads = [v for v, _, _ in vgh], [gk for _, gk, _ in vgh]
    w = weights_of(vals)
    curvature = 0
    for r, ks in zip(at, members):
        for k in ks:
            Ja = Js[k][list(active[k]), :]
            curvature += lam_g[r] * w[k] * ca.mtimes(Ja.T, ca.mtimes(vgh[k][2], Ja))
        if len(ks) > 1:
            v = {k: ca.mtimes(Js[k].T, grads[k]) for k in ks}
            mean = sum(w[k] * v[k] for k in ks)
            curvature -= lam_g[r] * kappa * (sum(w[k] * ca.mtimes(v[k], v[k].T) for k in ks) - ca.mtimes(mean, mean.T))
    hess = put_in(hess_lin, vals, grads) + curvature
    return g, _jac_g(ca, z, P, g_of_vals, jac), _hess_lag(ca, z, P, lam_f, lam_g, hess)


def _jac_g(ca, z, P, g, jac):
    """casadi's ``nlp_jac_g`` signature (IPOPT's ``jac_g`` option)."""
    return ca.Function("nlp_jac_g", [z, P], [g, jac], ["x", "p"], ["g", "jac_g_x"])


def _hess_lag(ca, z, P, lam_f, lam_g, hess):
    """casadi's ``nlp_hess_l`` signature (IPOPT's ``hess_lag`` option): the upper triangle."""
    return ca.Function("nlp_hess_l", [z, P, lam_f, lam_g], [ca.triu(hess)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
