"""The leg self-collision rows of the STL-MPC's NLP (``MpcConfig.collision``; crossed-leg steps allowed,
``allow_cross``), one per knot interval of the swing, built by :class:`SwingCollisionRows`.

* ``"mlp"`` (issue 13): the learned signed leg-leg clearance of :mod:`stlc.collision` (a tanh MLP,
  smooth) is kept >= ``clearance_min`` (0.02 m, ``specs/loco/collision.stl``) along the whole swing.
  Query, left-stance frame (a right stance mirrors y: side = -1):
  x = (s_x, side s_y, dz, p_x, side p_y, H + pelvis_offset) with s = X[4:6] the swing foot and
  p = X[0:2] the CoM (standing in for the pelvis horizontally), both relative to the stance foot
  (side s_y = -q). The MPC plans the swing foot in the plane; its height is the full model's
  swing profile dz = 16 h s^2 (1 - s)^2, h = ``swing_height`` (0.09 m), at the point's phase s in
  its step (the current step: (t_step + elapsed) / (t_step + T_1), a function of the variable T_1;
  later steps: (k + r) / N). Checked points: on every knot interval ``collision_points`` (3)
  equally spaced interior points and the interval's end knot, 4 per interval, 15 intervals: 60
  points, one constraint per interval, the soft-min of its points' clearances,
  -1/kappa log sum_k exp(-kappa h_k) >= clearance_min (``collision_kappa`` 400 /m: the soft-min is
  below the smallest h_k, by at most log(4)/kappa = 3.5 mm, so every point keeps the clearance; 15
  rows instead of 60 keep IPOPT's system the size of the ellipse problem's). The swing foot moves
  with a constant velocity on an interval, so the points lie exactly on its path; the CoM between
  knots is interpolated linearly (its arc over one knot is a few cm, and the clearance depends
  weakly on it). Coverage between the points (a Lipschitz margin argument) and its limits:
  :mod:`stlc.collision.swing`.
  Derivatives: exact, and cheap because of their structure. Each point's clearance is h(x_i(z))
  with a 6-input network h, so its Hessian is J_i^T H_i J_i + sum_m dh/dx_m d2x_{i,m}/dz2
  (J_i = dx_i/dz); the network's gradient and 6 x 6 Hessian are closed forms
  (:mod:`stlc.collision.derivatives`), and the NLP's constraint Jacobian and Hessian of the
  Lagrangian are assembled from them (:func:`stlc.collision.swing.structured_derivatives`: casadi's
  SX differentiation of everything but the network, plus the blocks) and given to IPOPT. casadi's
  own differentiation of the NLP with the network inside pushed each of the ~33 Hessian seed
  directions through all the networks (75 points then: a compiled tick took ~1.4 s).
  Outside the data's domain (dx in +-0.6, dy in [-0.6, 0.25], dz in [0, 0.15], pelvis height
  [0.85, 1.10], pelvis within (0.25, 0.15) of the feet's midpoint) the network extrapolates; the
  footholds' kinematic box keeps dx, dy of the footholds inside it, and the swing points between lie
  on segments between them; a CoM farther than (0.25, 0.15) from the feet's midpoint (a large push)
  is outside the data, where the tanh network saturates smoothly.
* ``"ellipse"``: the conservative analytic stand-in used before the learned model: the swing foot
  stays outside an ellipse around the stance foot, (s_x / a)^2 + (q / b)^2 >= 1, at every knot;
  this keeps it at least min(a, b) from the stance foot, which is more than the simulator's contact
  distance, and forces crossings to pass in front of or behind the stance foot.

With ``allow_cross=False`` there is no crossing to guard: q >= width_min at every knot instead
(q = -side s_y, the lateral swing offset on the swing leg's own side).
"""

from __future__ import annotations

from ..collision.swing import (
    clearance_inputs,
    interval_fractions,
    structured_derivatives,
)

__all__ = ["COLLISION_MODELS", "SwingCollisionRows"]

#: the leg self-collision constraints of a crossing plan (``MpcConfig.collision``)
COLLISION_MODELS = ("mlp", "ellipse")


class SwingCollisionRows:
    """Adds the self-collision row of each knot interval to the NLP under construction
    (:meth:`add`) and, at the end, makes the constraint vector (:meth:`finish`).

    ``T``: the step-duration variables; ``t_step0``: the parameter of the time already spent in the
    current step (the phase of a point in it depends on both)."""

    def __init__(self, gait, cfg, T, t_step0):
        if cfg.collision not in COLLISION_MODELS:
            raise ValueError(f"unknown collision model {cfg.collision!r}: use one of {', '.join(COLLISION_MODELS)}")
        self.g, self.c, self.T, self.t_step0 = gait, cfg, T, t_step0
        self.queries = []   # each learned-clearance row's 6-vector queries (the row itself is None)

    def add(self, con, X_start, X_end, side, j: int, k: int, dtj) -> None:
        """The row of knot interval k of step j (of duration ``dtj`` = T_j / N), from knot state
        ``X_start`` to ``X_end`` (stance ``side``), added by ``con(expr, lo, hi, tag)``."""
        c, g = self.c, self.g
        q = -side * X_end[5]      # lateral swing offset on the swing leg's own side
        if not c.allow_cross:
            con(q, g.width_min, float("inf"), (j, "nocross", k))
        elif c.collision == "ellipse":
            con((X_end[4] / c.keepout_a) ** 2 + (q / c.keepout_b) ** 2, 1.0, float("inf"), (j, "keepout", k))
        else:
            # the learned clearance at collision_points interior points and the interval's end knot
            N, group = c.knots, []
            for r in interval_fractions(c.collision_points):
                if j == 0:   # phase in the current step: t_step0 already spent, T_1 to go
                    phase = (self.t_step0 + (k + r) * dtj) / (self.t_step0 + self.T[0])
                else:
                    phase = (k + r) / N
                group.append(clearance_inputs(X_start, X_end, r, side, phase, g, c))
            self.queries.append(group)      # one row: the soft-min of the interval's points
            con(None, c.clearance_min, float("inf"), (j, "clear", k))

    def finish(self, z, P, f, g_rows) -> tuple:
        """``(g, custom)``: the SX constraint vector of ``g_rows`` (objective ``f``) and the solver
        options that give it the structured derivatives (empty without learned-clearance rows)."""
        import casadi as ca

        if not self.queries:
            return ca.vertcat(*g_rows), {}
        if self.c.clearance_hessian not in ("exact", "gauss-newton"):
            raise ValueError(f"MpcConfig.clearance_hessian must be 'exact' or 'gauss-newton', "
                             f"got {self.c.clearance_hessian!r}")
        # the network in the clearance rows; the exact constraint Jacobian and Hessian assembled from
        # its closed-form 6 x 6 blocks (stlc.collision.swing), handed to IPOPT
        g_vec, jac_g, hess_lag = structured_derivatives(z, P, f, g_rows, self.queries, self.c.collision_kappa,
                                                        curvature=self.c.clearance_hessian == "exact")
        return g_vec, {"jac_g": jac_g, "hess_lag": hess_lag}
