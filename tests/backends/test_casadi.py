"""The casadi backend against the numpy reference monitor: values, smooth bounds, derivatives, compiled
Functions, externs, the CLI cross-check, and the epigraph encoding in an NLP."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

ca = pytest.importorskip("casadi")
pytest.importorskip("stlc_casadi")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import stlc  # noqa: E402
from stlc import cli  # noqa: E402
from stlc.backend import Backend, get_backend  # noqa: E402
from stlc.diagnostics import BackendError, SpecError  # noqa: E402
from stlc.monitor import robustness_signal  # noqa: E402
from stlc.semantics import LogSumExp, Standard  # noqa: E402
from stlc_casadi import CasadiBackend  # noqa: E402
from stlc_casadi.backend import compile_spec  # noqa: E402
from stlc_casadi.epigraph import epigraph, negation_normal_form  # noqa: E402
from stlc_casadi.ops import CasadiOps  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SIGNALS = ("x", "y", "z")
HEADER = "signal x, y, z\nparam c = 0.5\n"


def numpy_rho(doc, name, signals, semantics=Standard(), dt=1.0):
    """The reference with clipped windows (no horizon check), as the casadi backend computes."""
    rho, _ = robustness_signal(doc.discretised(name, dt), signals, dt, semantics, doc.param_env(),
                               doc.functions("numpy"))
    return rho


def casadi_rho(doc, name, signals, semantics=Standard(), dt=1.0, **options):
    options.setdefault("check_horizon", False)  # compare on clipped windows, like numpy_rho
    return doc.robustness(name, signals, dt, semantics=semantics, backend="casadi", **options)


def assert_same(got, ref, tol=1e-9):
    got, ref = np.asarray(got, dtype=float).reshape(-1), np.asarray(ref, dtype=float).reshape(-1)
    assert got.shape == ref.shape
    assert np.array_equal(np.isposinf(got), np.isposinf(ref)), (got, ref)
    assert np.array_equal(np.isneginf(got), np.isneginf(ref)), (got, ref)
    finite = np.isfinite(ref)
    np.testing.assert_allclose(got[finite], ref[finite], rtol=0, atol=tol)


# ------------------------------------------------------------------------ the backend plugs in


def test_registered():
    backend = get_backend("casadi")
    assert isinstance(backend, CasadiBackend) and isinstance(backend, Backend)
    assert set(backend.semantics) == {"standard", "logsumexp"}
    assert set(backend.encodings) == {"expression", "epigraph"}


# ------------------------------------------------------------------------ hand-written formulas

HAND = {
    "always_bounded": "always[0, 3] (x > 0)",
    "eventually_shifted": "eventually[2, 5] (x > 0.5 and y < 1)",
    "past": "historically[1, 4] (x > y) or once[0, 2] (y > 0)",
    "unbounded": "always (x > -1) and eventually (y > 2)",
    "unbounded_shifted": "always[2, inf] (x > -1) or historically[3, inf] (y < 1)",
    "until_bounded": "(x > 0) until[1, 4] (y > 0.5)",
    "until_zero": "(x > 0) until[0, 2] (y > 0.5)",
    "until_unbounded": "(x > 0) until (y > 0)",
    "until_shifted_unbounded": "(x > 0) until[2, inf] (y > 0)",
    "since_bounded": "(x > 0) since[2, 6] (y > 0.5)",
    "since_unbounded": "(x + y > 0) since (z > 1)",
    "iff_empty": "(x > 0) iff (eventually[3, 3] (y > 0))",
    "constants": "always[5, 9] (eventually[1, 2] (x > 0)) or true",
    "false_window": "not (always[2, 3] (x > 0)) and eventually[4, 4] false",
    "nested_empty": "once[7, 9] (historically[3, 3] (x > 0)) iff (y > 0)",
    "until_of_empty": "(eventually[8, 8] (x > 0)) until[0, 3] (always[9, 9] (y > 0))",
    "terms": "abs(x) * 2 - sqrt(z ^ 2 + 1) / (1 + y ^ 2) >= min(x, y, c) and max(x, z) < 3",
    "lse_of_infinities": "eventually[0, 3] (always[2, 2] (x > 0) or always[2, 2] (y > 0))",
    "implication": "always[0, 2] ((x > 0) implies eventually[1, 2] (y > z))",
}


@pytest.fixture(scope="module")
def hand_doc():
    return stlc.loads(HEADER + "".join(f"spec {k} = {v}\n" for k, v in HAND.items()))


@pytest.mark.parametrize("n", [1, 2, 5, 13])
@pytest.mark.parametrize("semantics", [Standard(), LogSumExp(3.0), LogSumExp(40.0)], ids=str)
def test_hand_cases_equal_numpy(hand_doc, semantics, n):
    rng = np.random.default_rng(n)
    trace = {s: rng.normal(size=n) * 2 for s in SIGNALS}
    for name in HAND:
        assert_same(casadi_rho(hand_doc, name, trace, semantics), numpy_rho(hand_doc, name, trace, semantics))


def test_conformance_table():
    conformance = pytest.importorskip("conformance")
    for row in conformance.CONFORMANCE:
        conformance.check_row(row, lambda doc, name, signals, dt: casadi_rho(doc, name, signals, dt=dt))


def test_known_values():
    doc = stlc.loads("signal x\nspec pos = always[0, 1] (x > 0)\nspec late = eventually[2, 3] (x > 0)")
    np.testing.assert_array_equal(casadi_rho(doc, "pos", {"x": [3.0, 2.0, 5.0]}, dt=0.5), [2.0, 2.0, 5.0])
    # windows past the end of the trace are empty: -inf for eventually
    np.testing.assert_array_equal(casadi_rho(doc, "late", {"x": [1.0, 2.0, 4.0, 3.0]}), [4.0, 3.0, -np.inf, -np.inf])


# ------------------------------------------------------------------------ property tests

ATOMS = ["x > {c}", "y < {c}", "x - y >= {c}", "x * z <= {c}", "abs(z) < {c}"]
UNARY = ["always", "eventually", "historically", "once"]


@st.composite
def intervals(draw):
    kind = draw(st.sampled_from(["none", "bounded", "bounded", "lo_inf"]))
    lo = draw(st.integers(0, 5))
    if kind == "none":
        return ""
    if kind == "lo_inf":
        return f"[{lo}, inf]"
    return f"[{lo}, {lo + draw(st.integers(0, 7))}]"


def formulas(constants=True, iff=True):
    atom = st.builds(lambda a, c: a.format(c=c), st.sampled_from(ATOMS),
                     st.sampled_from(["-1", "0", "0.25", "1", "c"]))
    if constants:
        atom = st.one_of(atom, atom, atom, atom, st.sampled_from(["true", "false"]))
    connectives = ["and", "or", "implies"] + (["iff"] if iff else [])

    def extend(inner):
        return st.one_of(
            st.builds(lambda f: f"not ({f})", inner),
            st.builds(lambda a, b, op: f"({a}) {op} ({b})", inner, inner, st.sampled_from(connectives)),
            st.builds(lambda op, iv, f: f"{op}{iv} ({f})", st.sampled_from(UNARY), intervals(), inner),
            st.builds(lambda a, op, iv, b: f"({a}) {op}{iv} ({b})", inner, st.sampled_from(["until", "since"]),
                      intervals(), inner),
        )

    return st.recursive(atom, extend, max_leaves=5)


@st.composite
def traces(draw, max_n=16):
    n = draw(st.integers(1, max_n))
    values = st.floats(-4, 4, allow_nan=False, width=64)
    return {s: np.array(draw(st.lists(values, min_size=n, max_size=n))) for s in SIGNALS}


PROPERTY = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@PROPERTY
@given(formulas(), traces())
def test_standard_equals_numpy(text, trace):
    doc = stlc.loads(HEADER + f"spec s = {text}\n")
    assert_same(casadi_rho(doc, "s", trace), numpy_rho(doc, "s", trace))


@PROPERTY
@given(formulas(), traces(), st.sampled_from([0.5, 3.0, 20.0]))
def test_logsumexp_equals_numpy(text, trace, k):
    doc = stlc.loads(HEADER + f"spec s = {text}\n")
    got, ref = casadi_rho(doc, "s", trace, LogSumExp(k)), numpy_rho(doc, "s", trace, LogSumExp(k))
    # numpy's smooth iff is NaN where both sides are the same infinity (inf - inf); casadi gives the
    # smooth value of -|0| there, never NaN
    nan = np.isnan(ref)
    assert not np.isnan(got).any()
    assert_same(got[~nan], ref[~nan])


@settings(max_examples=60, deadline=None)
@given(traces(), st.sampled_from(UNARY), st.integers(0, 3), st.one_of(st.none(), st.integers(0, 6)),
       st.sampled_from([1.0, 5.0, 50.0]))
def test_smooth_window_bounds(trace, op, lo, length, k):
    hi = "inf" if length is None else lo + length
    doc = stlc.loads(HEADER + f"spec s = {op}[{lo}, {hi}] (x > 0)\n")
    exact = numpy_rho(doc, "s", trace)
    smooth = casadi_rho(doc, "s", trace, LogSumExp(k))
    n = len(trace["x"])
    top = None if length is None else lo + length
    future = op in ("always", "eventually")

    def window(t):
        if future:
            return range(t + lo, n if top is None else min(t + top, n - 1) + 1)
        return range(0 if top is None else max(t - top, 0), t - lo + 1)

    m = np.array([len(window(t)) for t in range(n)])
    finite = np.isfinite(exact)
    gap = np.log(np.maximum(m, 1)) / k + 1e-9
    if op in ("always", "historically"):
        assert np.all(smooth[finite] <= exact[finite] + 1e-9)
        assert np.all(smooth[finite] >= exact[finite] - gap[finite])
    else:
        assert np.all(smooth[finite] >= exact[finite] - 1e-9)
        assert np.all(smooth[finite] <= exact[finite] + gap[finite])
    assert np.array_equal(np.isinf(smooth), ~finite)


@settings(max_examples=60, deadline=None)
@given(formulas(iff=False), traces(), st.sampled_from([2.0, 20.0]))
def test_epigraph_lower_bound_is_sound(text, trace, k):
    """The smooth lower bound behind the epigraph's disjunctive nodes never exceeds the exact value."""
    doc = stlc.loads(HEADER + f"spec s = {text}\n")
    try:
        negation_normal_form(doc.discretised("s", 1.0))
    except BackendError:
        return  # a negated until/since: rejected by the epigraph, tested below
    from stlc_casadi.epigraph import SmoothLowerBound
    from stlc_casadi.ops import CasadiLowering

    n = len(trace["x"])
    ops = CasadiOps(n)
    cols = {s: ca.DM(v) for s, v in trace.items()}
    lowering = CasadiLowering(ops, SmoothLowerBound(k), cols, doc.param_env())
    bound = np.asarray(lowering.lower_formula(negation_normal_form(doc.discretised("s", 1.0))), float).ravel()
    exact = numpy_rho(doc, "s", trace)
    assert not np.isnan(bound).any()
    finite = np.isfinite(bound) & np.isfinite(exact)
    assert np.all(bound[finite] <= exact[finite] + 1e-9)
    assert np.all(bound[np.isposinf(bound)] <= exact[np.isposinf(bound)])


# ------------------------------------------------------------------------ derivatives


def _gradient_check(doc, name, semantics, n, seed, tol):
    rng = np.random.default_rng(seed)
    syms = {s: ca.SX.sym(s, n) for s in SIGNALS}
    rho = casadi_rho(doc, name, syms, semantics)
    X = ca.vertcat(*syms.values())
    at = 3  # a sample where every window of these hand cases is non-empty (n = 9)
    f = ca.Function("f", [X], [rho[at], ca.gradient(rho[at], X)])
    x0 = rng.normal(size=3 * n)
    value, grad = (np.asarray(v, float).ravel() for v in f(x0))
    trace = {s: x0[i * n:(i + 1) * n] for i, s in enumerate(SIGNALS)}
    assert_same(value, numpy_rho(doc, name, trace, semantics)[at:at + 1])
    assert np.isfinite(value).all()
    h = 1e-6
    fd = np.empty_like(x0)
    for i in range(x0.size):
        e = np.zeros_like(x0)
        e[i] = h
        fd[i] = (float(f(x0 + e)[0]) - float(f(x0 - e)[0])) / (2 * h)
    np.testing.assert_allclose(grad, fd, atol=tol)


@pytest.mark.parametrize("name", ["always_bounded", "eventually_shifted", "past", "unbounded", "until_bounded",
                                  "since_unbounded", "terms", "implication", "lse_of_infinities"])
def test_gradients_match_finite_differences(hand_doc, name):
    _gradient_check(hand_doc, name, LogSumExp(4.0), 9, 1, 1e-6)
    _gradient_check(hand_doc, name, Standard(), 9, 2, 1e-6)  # generic points: no ties


def test_derivatives_have_no_nan_at_empty_windows_and_constants(hand_doc):
    """Empty windows (+-inf), true/false and log-sum-exp over infinities: finite gradients and Hessians."""
    n = 6
    syms = {s: ca.SX.sym(s, n) for s in SIGNALS}
    X = ca.vertcat(*syms.values())
    x0 = np.random.default_rng(0).normal(size=3 * n)
    for semantics in (Standard(), LogSumExp(5.0)):
        for name in HAND:
            rho = casadi_rho(hand_doc, name, syms, semantics)
            total = ca.sum1(ca.if_else(ca.fabs(rho) < ca.inf, rho, 0))
            f = ca.Function("f", [X], [rho, ca.jacobian(rho, X), ca.hessian(total, X)[0]])
            value, jac, hess = (np.asarray(v, float) for v in f(x0))
            assert not np.isnan(value).any(), name
            assert np.all(np.isfinite(jac)) and np.all(np.isfinite(hess)), (name, semantics)
            # known-infinite samples are constants: no derivative at all
            assert np.all(jac[np.isinf(value).ravel()] == 0)


@settings(max_examples=40, deadline=None)
@given(formulas(), traces(max_n=10), st.sampled_from([Standard(), LogSumExp(0.5), LogSumExp(20.0)]))
def test_random_formulas_have_finite_derivatives(text, trace, semantics):
    """Whatever the formula (empty windows, true/false, iff of infinities), the Jacobian is finite and
    zero at the samples whose value is a known infinity."""
    doc = stlc.loads(HEADER + f"spec s = {text}\n")
    n = len(trace["x"])
    syms = {s: ca.SX.sym(s, n) for s in SIGNALS}
    X = ca.vertcat(*syms.values())
    rho = casadi_rho(doc, "s", syms, semantics)
    value, jac = (np.asarray(v, float) for v in ca.Function("f", [X], [rho, ca.jacobian(rho, X)])(
        np.concatenate(list(trace.values()))))
    assert not np.isnan(value).any() and np.all(np.isfinite(jac))
    assert np.all(jac[np.isinf(value).ravel()] == 0)


def test_no_infinity_inside_the_graph(hand_doc):
    """Infinities appear only as the output constants of empty windows, never inside an operation."""
    syms = {s: ca.SX.sym(s, 7) for s in SIGNALS}
    for name in ("lse_of_infinities", "constants", "until_of_empty", "nested_empty"):
        for semantics in (Standard(), LogSumExp(2.0)):
            rho = casadi_rho(hand_doc, name, syms, semantics)
            for i in range(rho.shape[0]):
                if not rho[i].is_constant():
                    assert "inf" not in str(rho[i]), (name, i)


# ------------------------------------------------------------------------ symbolic use


def test_symbolic_types_lists_and_mixed_numbers():
    doc = stlc.loads(HEADER + "spec s = always (x > c) and eventually[0, 3] (y < z)\n")
    n = 8
    rng = np.random.default_rng(3)
    trace = {s: rng.normal(size=n) for s in SIGNALS}
    ref = numpy_rho(doc, "s", trace)
    for kind in (ca.SX, ca.MX):
        syms = {s: kind.sym(s, n) for s in SIGNALS}
        rho = casadi_rho(doc, "s", syms)
        assert isinstance(rho, kind) and rho.shape == (n, 1)
        f = ca.Function("f", list(syms.values()), [rho])
        assert_same(f(*trace.values()), ref)
    # lists of scalars, some of them plain numbers (as an MPC builds its knots), and a row vector
    z = ca.SX.sym("z", n)
    signals = {"x": [z[i] for i in range(n)], "y": list(trace["y"]), "z": ca.DM(trace["z"]).T}
    rho = casadi_rho(doc, "s", signals)
    assert_same(ca.Function("f", [z], [rho])(trace["x"]), ref)
    # a symbolic param
    c = ca.SX.sym("c")
    rho = casadi_rho(doc, "s", {s: ca.DM(v) for s, v in trace.items()}, params={"c": c})
    assert_same(ca.Function("f", [c], [rho])(0.5), ref)
    # numbers only: a numpy array back
    out = casadi_rho(doc, "s", trace)
    assert isinstance(out, np.ndarray) and out.shape == (n,)


def test_symbolic_graph_is_fast_and_linear_in_n():
    doc = stlc.loads(HEADER + "spec s = always (x > c and y < 1) and eventually (always[0, 5] (z > 0)) "
                              "and ((x > 0) until (y > 1))\n")
    sizes = {}
    for n in (100, 400):
        syms = {s: ca.SX.sym(s, n) for s in SIGNALS}
        casadi_rho(doc, "s", syms, LogSumExp(10.0))  # warm the step-function cache
        start = time.perf_counter()
        rho = casadi_rho(doc, "s", syms, LogSumExp(10.0))
        elapsed = time.perf_counter() - start
        assert elapsed < 1.0, elapsed
        sizes[n] = ca.Function("f", list(syms.values()), [rho]).n_instructions()
    assert sizes[400] < 4.5 * sizes[100], sizes  # O(n) nodes


# ------------------------------------------------------------------------ compiled Functions and files


def test_compile_save_load_round_trip(tmp_path):
    doc = stlc.load(ROOT / "specs" / "reach_avoid.stl")
    from stlc.trace import read_trace

    trace = read_trace(ROOT / "examples" / "reach_avoid.csv")
    for name in doc.specs:
        info = doc.info(name)
        f = compile_spec(doc, name, trace.dt, samples=trace.n)
        path = tmp_path / f"{name}.casadi"
        f.save(str(path))
        g = ca.Function.load(str(path))
        X = np.column_stack([trace.signals[s] for s in info.signals])
        p = [doc.params[q] for q in info.params]
        rho0, rho = g(X, p)
        ref = numpy_rho(doc, name, trace.signals, dt=trace.dt)
        assert_same(rho, ref)
        assert float(rho0) == pytest.approx(ref[0], abs=1e-12)
        # params are inputs: the same as re-elaborating with another value where it is only in terms
    f = compile_spec(doc, "reach", trace.dt, samples=trace.n)
    info = doc.info("reach")
    X = np.column_stack([trace.signals[s] for s in info.signals])
    p = [doc.params[q] for q in info.params]
    p[info.params.index("goal_r")] = 0.9
    ref = numpy_rho(doc.with_params(goal_r=0.9), "reach", trace.signals, dt=trace.dt)
    assert_same(f(X, p)[1], ref)
    # exact derivatives with respect to the signal matrix
    jac = ca.Function("j", [f.mx_in(0), f.mx_in(1)], [ca.jacobian(f(f.mx_in(0), f.mx_in(1))[0], f.mx_in(0))])
    assert np.all(np.isfinite(np.asarray(jac(X, p))))


def test_cli_compile_writes_a_function(tmp_path, capsys):
    out = tmp_path / "{name}.casadi"
    code = cli.main(["compile", str(ROOT / "specs" / "reach_avoid.stl"), "--backend", "casadi", "--dt", "0.1",
                     "--spec", "safe", "-o", str(out)])
    assert code == 0
    line = capsys.readouterr().out
    assert "safe" in line and "rho0" in line
    f = ca.Function.load(str(tmp_path / "safe.casadi"))
    assert f.size_in(0) == (101, 2) and f.name_out() == ["rho0", "rho"]  # horizon 10 s = 100 samples, + 1
    # an unbounded spec needs --samples
    spec = tmp_path / "u.stl"
    spec.write_text("signal x\nspec u = always (x > 0)\n")
    assert cli.main(["compile", str(spec), "--backend", "casadi", "--dt", "1", "-o", str(out)]) == 2
    assert "E504" in capsys.readouterr().err
    assert cli.main(["compile", str(spec), "--backend", "casadi", "--dt", "1", "--samples", "7",
                     "-o", str(out)]) == 0


def test_cli_check_backend_casadi(capsys):
    args = ["check", str(ROOT / "specs" / "reach_avoid.stl"), str(ROOT / "examples" / "reach_avoid.csv"), "--json"]
    code_np = cli.main(args)
    ref = json.loads(capsys.readouterr().out)
    code = cli.main(args + ["--backend", "casadi"])
    got = json.loads(capsys.readouterr().out)
    assert code == code_np
    assert got["backend"] == "casadi"
    for a, b in zip(got["results"], ref["results"]):
        assert a["spec"] == b["spec"] and a["satisfied"] == b["satisfied"]
        assert a["robustness"] == pytest.approx(b["robustness"], abs=1e-9)


@pytest.mark.parametrize("extra, code", [([], 0), (["--param", "v_max=0.2"], 1)])
def test_stlc_check_backend_casadi_exit_code(extra, code):
    """The installed command line, end to end: the same verdict (exit status) as the numpy monitor."""
    import subprocess
    import sys

    args = [sys.executable, "-m", "stlc", "check", str(ROOT / "specs" / "reach_avoid.stl"),
            str(ROOT / "examples" / "reach_avoid.csv"), *extra]
    ref = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    got = subprocess.run(args + ["--backend", "casadi"], capture_output=True, text=True, cwd=ROOT)
    assert ref.returncode == got.returncode == code, got.stderr


# ------------------------------------------------------------------------ externs and errors


EXTERN = HEADER + "extern def dist(a, b)\nspec near = always[0, 2] (dist(x, y) < 1)\n"


def test_missing_extern_is_an_error():
    doc = stlc.loads(EXTERN)
    with pytest.raises(SpecError) as err:
        casadi_rho(doc, "near", {s: np.zeros(4) for s in SIGNALS})
    assert err.value.codes == ["E232"] and "casadi" in str(err.value)


def test_registered_extern():
    doc = stlc.loads(EXTERN)
    doc.register("dist", lambda a, b: np.sqrt((a - b) ** 2 + 1e-3))
    doc.register("dist", lambda a, b: ca.sqrt((a - b) ** 2 + 1e-3), backend="casadi")
    trace = {s: np.random.default_rng(5).normal(size=6) for s in SIGNALS}
    assert_same(casadi_rho(doc, "near", trace), numpy_rho(doc, "near", trace))


def test_bad_inputs_are_diagnostics():
    doc = stlc.loads(HEADER + "spec s = always (x > y)\n")
    from stlc.diagnostics import TraceError

    with pytest.raises(TraceError) as err:
        casadi_rho(doc, "s", {"x": np.zeros(3)})
    assert err.value.codes == ["E410"]
    with pytest.raises(TraceError) as err:
        casadi_rho(doc, "s", {"x": ca.SX.sym("x", 3), "y": ca.SX.sym("y", 4)})
    assert err.value.codes == ["E413"]
    with pytest.raises(BackendError) as err:
        casadi_rho(doc, "s", {"x": ca.SX.sym("x", 3), "y": ca.MX.sym("y", 3)})
    assert err.value.codes == ["E506"]


# ------------------------------------------------------------------------ the epigraph encoding


def test_epigraph_constraint_counts_and_exactness():
    doc = stlc.loads(HEADER + "spec s = always[0, 4] (x > 0 and y < 1) and historically (z > -1)\n"
                              "spec t = eventually[0, 3] (x > 0)\n"
                              "spec u = not (eventually[1, 2] (x < 0 or y > 2))\n")
    n = 6
    syms = {s: ca.SX.sym(s, n) for s in SIGNALS}
    g, aux = epigraph(doc, "s", syms, 1.0, 0.2)
    assert g.shape == (2 * 5 + 1, 1) and aux.shape == (0, 1)   # one per conjunct and sample; z only at t = 0
    g, _ = epigraph(doc, "u", syms, 1.0, 0.0)                    # not eventually (or) = always (and): exact
    assert g.shape == (4, 1)
    g, _ = epigraph(doc, "t", syms, 1.0, 0.0)                    # a disjunction: one smooth constraint
    assert g.shape == (1, 1)
    # with no disjunctive node, g >= 0 is exactly rho >= r
    rng = np.random.default_rng(0)
    f = ca.Function("g", list(syms.values()), [epigraph(doc, "s", syms, 1.0, 0.2).g])
    for _ in range(20):
        trace = {s: rng.normal(size=n) + 0.3 for s in SIGNALS}
        assert (np.min(np.asarray(f(*trace.values()))) >= 0) == (numpy_rho(doc, "s", trace)[0] >= 0.2)


def test_epigraph_rejects_what_has_no_lower_bound():
    doc = stlc.loads(HEADER + "spec a = (x > 0) iff (y > 0)\nspec b = not ((x > 0) until (y > 0))\n")
    syms = {s: ca.SX.sym(s, 4) for s in SIGNALS}
    for name in ("a", "b"):
        with pytest.raises(BackendError) as err:
            epigraph(doc, name, syms, 1.0)
        assert err.value.codes == ["E510"]


def test_epigraph_in_ipopt_gives_a_satisfying_trajectory():
    """A 1-D double integrator must stay in [-1, 3], reach x >= 2 for two samples within 12 samples and,
    until then, keep its speed below 0.5: minimise effort subject to the epigraph with r = 0.1; the
    numpy monitor re-checks the optimum."""
    doc = stlc.loads("signal x, v\n"
                     "spec mission = always (x >= -1 and x <= 3) and eventually[0, 12] (always[0, 1] (x >= 2))"
                     " and ((v <= 0.5) until (x >= 1.5))\n")
    n, dt, r = 16, 1.0, 0.1
    u = ca.SX.sym("u", n - 1)
    x, v = [ca.SX(0.0)], [ca.SX(0.0)]
    for k in range(n - 1):
        x.append(x[-1] + dt * v[-1])
        v.append(v[-1] + dt * u[k])
    signals = {"x": ca.vertcat(*x), "v": ca.vertcat(*v)}
    g, aux = epigraph(doc, "mission", signals, dt, r, k=30.0)
    solver = ca.nlpsol("s", "ipopt", {"x": ca.vertcat(u, aux), "f": ca.sumsqr(u), "g": g},
                       {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"})
    sol = solver(x0=0.1, lbg=0, ubg=ca.inf)
    assert solver.stats()["success"]
    traj = ca.Function("traj", [u], [signals["x"], signals["v"]])(sol["x"][: n - 1])
    trace = {"x": np.asarray(traj[0]).ravel(), "v": np.asarray(traj[1]).ravel()}
    rho = numpy_rho(doc, "mission", trace, dt=dt)[0]
    assert rho >= r - 1e-6
    # the same problem through the (non-smooth) exact expression holds the same constraint
    rho_expr = casadi_rho(doc, "mission", signals, dt=dt)[0]
    assert float(ca.Function("r", [u], [rho_expr])(sol["x"][: n - 1])) == pytest.approx(rho, abs=1e-9)


def test_undefined_terms():
    doc = stlc.loads(HEADER + "spec s = sqrt(x) > 0\nspec d = 1 / 0 > x\nspec p = 0 ^ -1 > x\n")
    from stlc.diagnostics import TraceError

    with pytest.raises(TraceError) as err:
        casadi_rho(doc, "s", {"x": np.array([1.0, -1.0])})
    assert err.value.codes == ["E402"] and "sample 1" in str(err.value)
    for name in ("d", "p"):  # a zero denominator is undefined for casadi's numbers as for numpy
        for rho in (casadi_rho, numpy_rho):
            with pytest.raises(TraceError) as err:
                rho(doc, name, {"x": np.array([1.0, 2.0])})
            assert err.value.codes == ["E402"]


@pytest.mark.parametrize("semantics", [Standard(), LogSumExp(3.0)], ids=str)
def test_mx_signals_equal_numpy(hand_doc, semantics):
    n = 7
    rng = np.random.default_rng(11)
    trace = {s: rng.normal(size=n) for s in SIGNALS}
    syms = {s: ca.MX.sym(s, n) for s in SIGNALS}
    for name in HAND:
        rho = casadi_rho(hand_doc, name, syms, semantics)
        assert isinstance(rho, ca.MX)
        got = ca.Function("f", list(syms.values()), [rho])(*trace.values())
        assert_same(got, numpy_rho(hand_doc, name, trace, semantics))
