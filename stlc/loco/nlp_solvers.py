"""The STL-MPC NLP's solvers: their casadi options (:func:`solver_options`), building them, compiled
to C (:func:`build_solvers`), and the routing of casadi's evaluation warnings during a solve
(:class:`CountEvalWarnings`).

Solver: FATROP (default) or IPOPT, both with the exact Hessian, warm-started from the shifted
previous solution (IPOPT also from the shifted multipliers, ``mu_init`` 1e-4; FATROP's multipliers
start cold, ``mu_init`` 0.1, see MpcConfig); the NLP's functions are compiled to C (``codegen=True``,
cached on disk: :mod:`stlc.loco.codegen`). What happens when a solve fails: :mod:`stlc.loco.mpc`.

With the learned clearance the NLP's constraint Jacobian and Hessian of the Lagrangian are the
structured derivatives of :mod:`stlc.collision.swing`, given to the solver as options (FATROP through
casadi takes none, and differentiates the NLP as a whole). The first solver is then IPOPT
(``MpcConfig.mlp_solver = "ipopt"``, the default, with its iteration-capped quiet-tick solve), or
casadi's ``sqpmethod`` (``"sqp"``) with IPOPT as its backup. The SQP method solves, at each iterate
z_k with multipliers lam_k, the QP

    min_d  grad f(z_k)^T d + 1/2 d^T H_k d    s.t.  lbg <= g(z_k) + J(z_k) d <= ubg,  lbx <= z_k + d <= ubx

with H_k the exact Hessian of the Lagrangian (:func:`sqp_derivatives`; QP solver DAQP,
``MpcConfig.qp_solver``, a dual active-set method for dense convex QPs), steps along d with a line
search on an l1 merit function, and stops when the primal and dual infeasibilities are below ``tol``.
Why it was tried: a warm-started tick starts at the shifted previous plan, often optimal to ``tol``
already; the SQP method accepts it after one evaluation of the derivatives, where IPOPT must first
bring its barrier parameter down (2-5 iterations of ~3 ms). On bench/mpc.py's reduced-model walk the
tick's CPU median fell 4.6x (3.1 vs 14.1 ms; p95 29.6 vs 32.6 ms; bench/README.md). Why it is not the
default: H_k is indefinite wherever the robustness' log-sum-exp soft-max splits between keyframes
(eigenvalues down to -700, from the cost's -w_rho rho: the rest of the cost is convex), and then the
convex QP fails and the SQP method stops at its first iteration. That is the case early in each
stance, and beyond ~1e-3 of the optimum elsewhere (tests/loco/test_collision_mpc.py). The reduced
model's plant is the MPC's own model, so there the shifted plan is optimal and the SQP method answers
most ticks; on Cassie (model mismatch at every tick, ``tol`` 1e-6) it answered 1 of 91 ticks of a
3 s walk, the capped IPOPT solve the rest, and the plan median was 19.9-20.2 ms against 18.5-19.3 ms
with IPOPT first (stlc sim, 0.6 m/s, passivity WBC, 33 ms latency). casadi's own convexification was
no way out: ``eigen-clip`` / ``eigen-reflect`` ended solves without a status (``stats()`` raises, in
casadi 3.8.2), ``regularize`` (a Gershgorin shift) made the steps so short that such solves took 15+
iterations, and a Python callback clipping (or reflecting) the eigenvalues with numpy still left
52-60 of 77 recorded ones at 15 iterations.

NaN evaluations: when IPOPT tries a point where a function is not finite (large pushes), casadi
prints "nlp_g failed: NaN detected ..." and IPOPT backtracks. Those lines are counted in
``stats["nan_evals"]`` instead of printed (:class:`CountEvalWarnings`); other output passes through.
"""

from __future__ import annotations

from .codegen import compile_nlp

__all__ = ["CountEvalWarnings", "build_solvers", "solver_options"]


#: options that silence a QP solver's own printing (qpOASES prints its licence and every solve)
QP_QUIET = {"qpoases": {"printLevel": "none"}, "osqp": {"osqp": {"verbose": False}},
            "qrqp": {"print_iter": False, "print_header": False, "print_info": False}}


def solver_options(name: str, cfg, nz: int, ng: int, max_iter: int | None = None) -> dict:
    """The casadi ``nlpsol`` options of solver ``name`` for the NLP with nz variables and ng constraints
    (``max_iter``: the iteration limit, ``cfg.max_iter`` by default)."""
    c = cfg
    # no parameter multipliers: the MPC never reads lam_p, and casadi computes it after every solve
    # with one more evaluation of the Lagrangian's gradient (its nlp_grad; 1.1 of 2.8 ms of a
    # converged learned-clearance solve, bench/README.md)
    common = {"print_time": False, "calc_lam_p": False}
    if name == "fatrop":
        # FATROP on the NLP as one dense stage (no dynamics: single shooting): its Riccati
        # recursion degenerates to one dense KKT solve with BLASFEO, much cheaper per iteration
        # than IPOPT + MUMPS on a problem this small (0.3 vs 0.8 ms in a probe).
        return {
            **common,
            "structure_detection": "manual", "N": 1, "nx": [0, 0], "nu": [nz, 0], "ng": [ng, 0],
            "fatrop.print_level": 0,
            "fatrop.mu_init": c.mu_init,
            "fatrop.tol": c.tol,
            "fatrop.tol_acceptable": 10 * c.tol,
            "fatrop.max_iter": c.max_iter if max_iter is None else max_iter,
            **({"fatrop.bound_push": c.bound_push} if c.bound_push else {}),
        }
    if name == "sqp":
        return {
            **common,
            "qpsol": c.qp_solver,
            "qpsol_options": {"error_on_fail": False, **QP_QUIET.get(c.qp_solver, {})},
            "max_iter": c.sqp_max_iter if max_iter is None else max_iter,
            "tol_pr": c.tol, "tol_du": c.tol,
            "print_header": False, "print_iteration": False, "print_status": False,
            "error_on_fail": False,
        }
    if name == "ipopt":
        return {
            **common,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6,
            "ipopt.warm_start_slack_bound_push": 1e-6,
            "ipopt.tol": c.tol,
            "ipopt.acceptable_tol": 10 * c.tol,
            "ipopt.acceptable_iter": 2,
            "ipopt.max_iter": c.max_iter if max_iter is None else max_iter,
            "ipopt.hessian_approximation": "exact",
        }
    raise ValueError(f"unknown solver {name!r}: use 'fatrop', 'ipopt' or (with the learned clearance) 'sqp'")


def build_solvers(nlp: dict, cfg, nz: int, ng: int, custom: dict) -> tuple:
    """The solvers of ``nlp`` (casadi's dict with x, p, f, g), compiled to C when ``cfg.codegen``.

    ``custom``: derivatives given to the solver as options (``jac_g``, ``hess_lag`` in IPOPT's
    signatures; the learned clearance). Without them the solvers are ``cfg.solver`` and
    ``cfg.backup_solver``; with them ``cfg.mlp_solver`` ("ipopt" or "sqp") and, after the SQP
    method, IPOPT, and with ``cfg.mlp_max_iter`` > 0 ``"capped"``: the same IPOPT stopped after that
    many iterations (MpcConfig). Returns ``(solvers, codegen_paths)``: name -> casadi solver
    (each under its own name and under its role, ``"first"`` and, if there are two, ``"backup"``),
    and name -> compiled library."""
    import casadi as ca

    if custom:
        if cfg.mlp_solver not in ("sqp", "ipopt"):
            raise ValueError(f"MpcConfig.mlp_solver must be 'sqp' or 'ipopt', got {cfg.mlp_solver!r}")
        # FATROP (through casadi) takes no user derivatives; a retry with the same solver would
        # repeat the same iterations, so the backup is IPOPT and, first, the SQP method or IPOPT
        names = list(dict.fromkeys([cfg.mlp_solver, "ipopt"]))
    else:
        names = list(dict.fromkeys([cfg.solver] + ([cfg.backup_solver] if cfg.backup_solver else [])))
    solvers, codegen_paths = {}, {}
    for name in names:
        given = (sqp_derivatives(nlp, custom) if name == "sqp" else custom) if custom else {}
        solvers[name], path = _solver(name, nlp, cfg, solver_options(name, cfg, nz, ng), given)
        if path:
            codegen_paths[name] = path
    if custom and cfg.mlp_max_iter > 0:
        # the same NLP stopped after mlp_max_iter iterations (solver options do not enter the
        # generated C: this reuses the compiled library)
        opts = solver_options("ipopt", cfg, nz, ng, max_iter=int(cfg.mlp_max_iter))
        solvers["capped"] = (ca.nlpsol("stl_mpc_capped", "ipopt", codegen_paths["ipopt"], opts) if "ipopt" in codegen_paths
                             else ca.nlpsol("stl_mpc_capped", "ipopt", nlp, {**opts, **custom}))
    for role, name in zip(("first", "backup"), names):
        solvers[role] = solvers[name]
    return solvers, codegen_paths


def _solver(name: str, nlp: dict, cfg, opts: dict, given: dict) -> tuple:
    """One solver of ``nlp`` with options ``opts`` and the derivatives ``given``, compiled to C when
    ``cfg.codegen`` (the same NLP, its functions as compiled C; the library holds the given
    functions under the names the solver loads them by). Returns (solver, library path or None)."""
    import casadi as ca

    plugin = {"sqp": "sqpmethod"}.get(name, name)
    solver = ca.nlpsol("stl_mpc_" + name, plugin, nlp, {**opts, **given})
    so = compile_nlp(solver, given_functions=bool(given)) if cfg.codegen else None
    if so is None:
        return solver, None
    return ca.nlpsol("stl_mpc_" + name, plugin, so, opts), so


def sqp_derivatives(nlp: dict, custom: dict) -> dict:
    """``sqpmethod``'s ``jac_fg`` and ``hess_lag`` from IPOPT's ``jac_g`` and ``hess_lag`` (``custom``):
    (x, p) -> (f, grad f, g, dg/dx), and the full symmetric Hessian of the Lagrangian (IPOPT's is its
    upper triangle U: U + U^T - diag U)."""
    import casadi as ca

    z, P = nlp["x"], nlp["p"]
    jac_g, hess_triu = custom["jac_g"], custom["hess_lag"]
    x, p = ca.MX.sym("x", z.shape[0]), ca.MX.sym("p", P.shape[0])
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", jac_g.size1_out(0))
    f, grad_f = ca.Function("f_grad", [z, P], [nlp["f"], ca.gradient(nlp["f"], z)])(x, p)
    g, jac = jac_g(x, p)
    U = hess_triu(x, p, lam_f, lam_g)
    return {
        "jac_fg": ca.Function("nlp_jac_fg", [x, p], [f, grad_f, g, jac], ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [U + U.T - ca.diag(ca.diag(U))],
                                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
    }


class CountEvalWarnings:
    """Route casadi's evaluation warnings ("nlp_g failed: NaN detected for output g ...") during a
    solve into ``stats["nan_evals"]`` instead of stderr. IPOPT treats such an evaluation as a failed
    trial point and backtracks, so they are not errors, but they cluttered ``stlc walk``'s output.
    casadi writes its messages through Python's ``sys.stderr`` in pieces; they are collected into
    lines, the NaN/Inf warnings counted and any other line passed on unchanged."""

    def __init__(self, stats: dict):
        self.stats = stats

    def write(self, text: str) -> int:
        self._buf += text
        while "\n" in self._buf:
            line, self._buf = self._buf.split("\n", 1)
            self._line(line + "\n")
        return len(text)

    def _line(self, line: str) -> None:
        if "NaN detected" in line or "Inf detected" in line:
            self.stats["nan_evals"] = self.stats.get("nan_evals", 0) + 1
        else:
            self._stderr.write(line)

    def flush(self) -> None:
        pass

    def __enter__(self):
        import sys

        self._stderr, self._buf = sys.stderr, ""
        sys.stderr = self
        return self

    def __exit__(self, *exc):
        import sys

        sys.stderr = self._stderr
        if self._buf:
            self._line(self._buf)
        return False
