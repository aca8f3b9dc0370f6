"""The cvxpy backend of stlc: STL robustness as LP or mixed-integer (big-M) constraints.

    >>> import cvxpy as cp, stlc
    >>> doc = stlc.loads("signal x\\nspec reach = eventually[0, 3] (x >= 1)")
    >>> x = cp.Variable(4, bounds=[-2, 2])
    >>> enc = doc.robustness("reach", {"x": x}, dt=1.0, backend="cvxpy", encoding="milp")
    >>> _ = enc.problem(constraints=[x <= 1.5]).solve(solver=cp.HIGHS)
    >>> round(float(enc.rho.value), 6)
    0.5

``stlc.backend.robustness("cvxpy", doc, name, signals, dt, encoding="milp"|"lp", **options)`` (or
``doc.robustness(..., backend="cvxpy")``):

* with cvxpy expressions as signals (shape ``(N,)`` each) it returns an :class:`Encoding` (``rho`` at
  ``t = 0``, its ``constraints`` and ``stats``; see :func:`stlc_cvxpy.encoding.encode` for the options
  ``bounds``, ``big_m``, ``times``, ``bound``, ``windows``, ``memo``);
* with numpy arrays (``stlc check --backend cvxpy``) it pins the signals to them (cvxpy Variables with
  equality constraints), encodes the robustness at *every* sample, maximises their sum with HiGHS (one
  solve: each value is a lower bound of its robustness, and all are exact together), polishes by
  re-solving the LP with the binaries fixed, and returns the optimum as a numpy array of length ``N``:
  the encoding's robustness signal, to compare with the numpy monitor's. See :func:`solve_fixed` for
  ``fixed_bounds`` (``"sample"``, default, or ``"range"``, which leaves the binaries to the solver).

cvxpy is imported only when the backend is used (as cvxpy's own optional solvers are).
"""

from __future__ import annotations

from typing import Any, Mapping

from stlc.backend import LoweringBackend
from stlc.document import SignalProblem

__all__ = ["CvxpyBackend", "encode", "Encoding", "Stats", "solve_fixed"]


class CvxpyBackend(LoweringBackend):
    """The ``cvxpy`` entry of the ``stlc.backends`` group (see :mod:`stlc.backend` and the module
    docstring). Every node class is lowered; the fragment is a matter of position, checked while
    encoding (E510 at the smallest offending sub-formula): every atom affine in the signals (``^``,
    ``abs``, ``sqrt``, ``min``, ``max`` and externs only where their value is), and for ``lp`` no
    extremum that needs a binary."""

    name = "cvxpy"
    description = ("robustness as LP (concave fragment) or big-M MILP constraints over atoms affine in the "
                   "signals, solved with HiGHS")
    requires = ("cvxpy", "highspy")
    semantics = ("standard",)
    encodings = ("lp", "milp")
    unsupported: Mapping[str, str] = {}

    def numbers(self, value):
        import cvxpy as cp

        return None if isinstance(value, cp.Expression) else value

    def read_signal(self, value) -> tuple[Any, int]:
        """A cvxpy expression (or numbers) of shape ``(N,)``."""
        import numpy as np

        shape = getattr(value, "shape", None)
        shape = np.shape(value) if shape is None else shape
        if len(shape) != 1:
            raise SignalProblem("E411", f"must have shape (N,), got {tuple(shape)}")
        return value, shape[0]

    def lower(self, compiled, signals, semantics, params, functions, *, encoding: str = "milp", **options):
        from .encoding import encode

        if signals.numeric:
            return solve_fixed(compiled.formula, signals.arrays, n=signals.n, encoding=encoding, params=params,
                               functions=functions, **options)
        return encode(compiled.formula, dict(signals.arrays), encoding=encoding, params=params,
                      functions=functions, n=signals.n, **options)


def solve_fixed(formula, arrays: Mapping[str, Any], *, n: int | None = None, encoding: str = "milp", params=(),
                functions=(), fixed_bounds: str = "sample", polish: bool = True,
                solver_options: Mapping[str, Any] | None = None, **options):
    """The optimum of the encoding with the signals pinned to ``arrays``, at every sample (numpy array);
    ``n`` samples (default: the arrays' length, which a formula that reads no signal does not have).

    Each signal becomes a cvxpy ``Variable`` constrained equal to its samples. Its bounds (for big-M) are
    ``fixed_bounds="sample"`` (default): the samples themselves, the tightest interval bounds there are,
    which make every big-M relaxation exact and the MILP easy; or ``"range"``: the trace's overall
    ``[min, max]``, which leaves the binaries to the solver (what the tests use to exercise the big-M
    rows). With sample bounds one MILP maximises the sum of the robustness at every sample (each is a
    lower bound and all are exact together); with range bounds each sample is its own solve, since
    branch and bound on a sum of many independent, weakly relaxed maxima is exponential.
    """
    import cvxpy as cp
    import numpy as np

    from .encoding import encode

    arrays = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
    if n is None:   # the signals' length; a formula that reads no signal needs ``n``
        n = len(next(iter(arrays.values()))) if arrays else 1
    variables = {k: cp.Variable(n, name=k) for k in arrays}
    if fixed_bounds == "sample":
        bounds = {k: (a, a) for k, a in arrays.items()}
    elif fixed_bounds == "range":
        bounds = {k: (float(a.min()), float(a.max())) for k, a in arrays.items()}
    else:
        raise ValueError(f"fixed_bounds must be 'sample' or 'range', got {fixed_bounds!r}")
    bounds.update(options.pop("bounds", None) or {})
    enc = encode(formula, variables, encoding=encoding, params=params, functions=functions, bounds=bounds,
                 times="all", n=n, **options)
    pins = [variables[k] == arrays[k] for k in arrays]
    symbolic = [isinstance(v, cp.Expression) for v in enc.values]
    out = np.array([np.nan if s else v for s, v in zip(symbolic, enc.values)], dtype=float)
    if enc.vector is None:
        return out
    opts = {"mip_rel_gap": 0.0, "mip_abs_gap": 1e-10, "mip_feasibility_tolerance": 1e-9,
            "primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}
    opts.update(solver_options or {})
    if fixed_bounds == "sample":
        solver = _Solver(cp.sum(enc.vector), enc, pins, opts, encoding, polish)
        solver.solve()
        out[np.array(symbolic)] = np.asarray(enc.vector.value, dtype=float).reshape(-1)
        return out
    # Loose bounds: one solve per sample (a parametrised objective, compiled once), because branch and
    # bound on the sum of many independent, weakly relaxed maxima is exponential.
    weight = cp.Parameter(enc.vector.shape[0], nonneg=True)
    solver = _Solver(weight @ enc.vector, enc, pins, opts, encoding, polish)
    values = np.empty(enc.vector.shape[0])
    for i in range(values.size):
        onehot = np.zeros(values.size)
        onehot[i] = 1.0
        weight.value = onehot
        solver.solve()
        values[i] = float(np.asarray(enc.vector.value).reshape(-1)[i])
    out[np.array(symbolic)] = values
    return out


class _Solver:
    """The MILP, and the LP with its binaries fixed (a Parameter), each compiled once."""

    def __init__(self, objective, enc, pins, opts, encoding, polish):
        import cvxpy as cp

        self.enc, self.opts, self.encoding = enc, opts, encoding
        self.milp = cp.Problem(cp.Maximize(objective), [*enc.constraints, *pins])
        self.lp = None
        if polish and enc.binaries is not None:
            # The binaries pinned to the MILP's rounded choice: HiGHS then solves an LP (after presolve)
            # at its tighter LP tolerances.
            self.fixed = cp.Parameter(enc.binaries.shape[0])
            self.lp = cp.Problem(cp.Maximize(objective), [*enc.constraints, *pins, enc.binaries == self.fixed])

    def solve(self):
        import numpy as np

        from stlc.diagnostics import BackendError, Diagnostic

        # warm_start=False: with cvxpy 1.9 / highspy 1.16, re-solving a MILP after a Parameter changed
        # warm-starts HiGHS from the previous solution and can return it as "optimal" (a wrong optimum;
        # regression test: test_per_sample_resolves_are_not_warm_started).
        self.milp.solve(solver="HIGHS", warm_start=False, **self.opts)
        if self.milp.status not in ("optimal", "optimal_inaccurate"):
            raise BackendError([Diagnostic(
                "E520", f"HiGHS found no optimum of the {self.encoding} encoding with the signals fixed "
                        f"(status: {self.milp.status})",
                help="pass bounds=... (or a larger big_m) if the default big-M is too small for these signals")])
        if self.lp is not None:
            self.fixed.value = np.round(self.enc.binaries.value)
            self.lp.solve(solver="HIGHS", warm_start=False, **{k: v for k, v in self.opts.items() if not k.startswith("mip")})


def __getattr__(name):  # lazy re-exports: importing stlc_cvxpy must not import cvxpy
    if name in ("encode", "Encoding", "Stats"):
        from . import encoding

        return getattr(encoding, name)
    raise AttributeError(name)
