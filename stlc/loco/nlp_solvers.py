"""The STL-MPC NLP's solvers: their casadi options (:func:`solver_options`), building them, compiled
to C (:func:`build_solvers`), and the routing of casadi's evaluation warnings during a solve
(:class:`CountEvalWarnings`).

Solver: FATROP (default) or IPOPT, both with the exact Hessian (with the learned clearance IPOPT
only, given the structured derivatives as its ``jac_g`` / ``hess_lag``: FATROP through casadi takes
none, and differentiates the NLP as a whole), warm-started from the shifted previous solution (IPOPT
also from the shifted multipliers, ``mu_init`` 1e-4; FATROP's multipliers start cold, ``mu_init``
0.1, see MpcConfig); the NLP's functions are compiled to C (``codegen=True``, cached on disk:
:mod:`stlc.loco.codegen`). What happens when a solve fails: :mod:`stlc.loco.mpc`.

NaN evaluations: when IPOPT tries a point where a function is not finite (large pushes), casadi
prints "nlp_g failed: NaN detected ..." and IPOPT backtracks. Those lines are counted in
``stats["nan_evals"]`` instead of printed (:class:`CountEvalWarnings`); other output passes through.
"""

from __future__ import annotations

from .codegen import compile_nlp

__all__ = ["CountEvalWarnings", "build_solvers", "solver_options"]


def solver_options(name: str, cfg, nz: int, ng: int, max_iter: int | None = None) -> dict:
    """The casadi ``nlpsol`` options of solver ``name`` for the NLP with nz variables and ng constraints
    (``max_iter``: the iteration limit, ``cfg.max_iter`` by default)."""
    c = cfg
    max_iter = c.max_iter if max_iter is None else max_iter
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
            "fatrop.max_iter": max_iter,
            **({"fatrop.bound_push": c.bound_push} if c.bound_push else {}),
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
            "ipopt.max_iter": max_iter,
            "ipopt.hessian_approximation": "exact",
        }
    raise ValueError(f"unknown solver {name!r}: use 'fatrop' or 'ipopt'")


def build_solvers(nlp: dict, cfg, nz: int, ng: int, custom: dict) -> tuple:
    """The solvers ``cfg.solver`` and ``cfg.backup_solver`` of ``nlp`` (casadi's dict with x, p, f, g),
    compiled to C when ``cfg.codegen``. ``custom``: derivatives given to the solver as options
    (``jac_g``, ``hess_lag``; the learned clearance); then both names map to one IPOPT, and with
    ``cfg.mlp_max_iter`` > 0 a second one, ``"capped"``, stops after that many iterations (MpcConfig).
    Returns ``(solvers, codegen_paths, cap)``: name -> casadi solver, name -> compiled library, and
    the iteration cap (0: none, the solvers run to ``cfg.max_iter``)."""
    import casadi as ca

    c = cfg
    solvers, codegen_paths = {}, {}
    names = [c.solver] + ([c.backup_solver] if c.backup_solver else [])
    cap = 0
    if custom:
        # FATROP (through casadi) takes no user derivatives: with the learned clearance the
        # solver is IPOPT, once (a retry with the same solver would repeat the same iterations)
        names = ["ipopt"]
        cap = max(int(c.mlp_max_iter), 0)
    for name in dict.fromkeys(names):
        opts = solver_options(name, c, nz, ng)
        solver = ca.nlpsol("stl_mpc_" + name, name, nlp, {**opts, **custom})
        if c.codegen:
            so = compile_nlp(solver, given_functions=bool(custom))
            if so is not None:
                # the same NLP, its functions (exact gradients, Jacobian, Hessian) as compiled C
                # (the library holds the custom nlp_jac_g / nlp_hess_l under their names)
                solver = ca.nlpsol("stl_mpc_" + name, name, so, opts)
                codegen_paths[name] = so
        solvers[name] = solver
        if cap and name == "ipopt":
            # the same NLP stopped after ``cap`` iterations (solver options do not enter the
            # generated C: this reuses the compiled library)
            solvers["capped"] = ca.nlpsol("stl_mpc_capped", name, codegen_paths.get(name, nlp),
                                          {**solver_options(name, c, nz, ng, max_iter=cap),
                                           **({} if name in codegen_paths else custom)})
    for name in dict.fromkeys([c.solver] + ([c.backup_solver] if c.backup_solver else [])):
        solvers.setdefault(name, solvers["ipopt"])
        if "ipopt" in codegen_paths:
            codegen_paths.setdefault(name, codegen_paths["ipopt"])
    return solvers, codegen_paths, cap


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
