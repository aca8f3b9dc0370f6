"""The cvxpy backend: LP and big-M MILP encodings agree with the numpy monitor; what they cannot express
is E510 on the smallest sub-formula; the memo shares what the unrolling repeats."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

import stlc

cp = pytest.importorskip("cvxpy")
pytest.importorskip("highspy")

from stlc.backend import get_backend, robustness  # noqa: E402
from stlc.diagnostics import BackendError  # noqa: E402

from stlc_cvxpy.encoding import encode  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-6


def spec(body: str, signals: str = "x, y", extra: str = "") -> stlc.Document:
    return stlc.loads(f"signal {signals}\n{extra}spec s = {body}\n")


def backend():
    return get_backend("cvxpy")


def fixed(doc, sig, **options):
    """Robustness signal through the backend's numpy path (signals pinned, one MILP/LP)."""
    options.setdefault("fixed_bounds", "range")
    return robustness(backend(), doc, "s", sig, 1.0, check_horizon=False, **options)


def reference(doc, sig):
    return doc.robustness("s", sig, 1.0, check_horizon=False)


def assert_same(got, ref):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    assert np.array_equal(np.isposinf(got), np.isposinf(ref)) and np.array_equal(np.isneginf(got), np.isneginf(ref))
    finite = np.isfinite(ref)
    np.testing.assert_allclose(got[finite], ref[finite], atol=TOL, rtol=0)


# ---------------------------------------------------------------------------- registration


def test_registered_with_capabilities():
    b = backend()
    assert b.name == "cvxpy" and b.semantics == ("standard",) and set(b.encodings) == {"lp", "milp"}
    assert set(b.requires) >= {"cvxpy"}


def test_pow_and_calls_in_constant_terms_are_fine():
    doc = spec("always[0, 2] (x >= c ^ 2 - abs(-1) and x <= max(c, 3) + sqrt(4))", "x", "param c = 1.5\n")
    sig = {"x": np.array([1.0, 2.0, 0.5, 4.0])}
    assert_same(fixed(doc, sig), reference(doc, sig))


def test_smooth_semantics_is_refused():
    doc = spec("always[0, 1] (x >= 0)")
    with pytest.raises(BackendError) as err:
        robustness(backend(), doc, "s", {"x": np.zeros(3), "y": np.zeros(3)}, 1.0, semantics=stlc.LogSumExp(5))
    assert err.value.diagnostics[0].code == "E505"


# ---------------------------------------------------------------------------- hand cases (MILP)

X = np.array([0.5, -1.0, 2.0, 0.25, -0.5, 1.5])
Y = np.array([1.0, 0.0, -2.0, 0.5, 3.0, -1.0])
HAND = [
    # spec, robustness at t = 0 by hand
    ("x >= 0", 0.5),
    ("eventually[0, 3] (x >= 0)", 2.0),
    ("always[0, 3] (x >= -2)", 1.0),
    ("eventually[2, 4] (x <= 0)", 0.5),                        # max(-2, -0.25, 0.5)
    ("not eventually[0, 2] (x >= 1)", -1.0),
    ("(x >= 0) or (y >= 2)", 0.5),
    ("(x >= 0) iff (y >= 0)", -0.5),
    ("(y >= 0) until[0, 4] (x >= 1)", 0.0),                   # y drops to -2 at 2: max(min(1,..)...)
    ("eventually[4, 10] (y >= 0)", 3.0),                      # clipped window [4, 5]
    ("eventually[7, 9] (x >= 0)", -math.inf),                 # empty window
    ("always[7, 9] (x >= 0)", math.inf),
    ("(x >= -1) until[0, inf] (y >= 2)", 2.0 - 2.0),          # holds to 4 with min f = min(1.5, 0, 3, 1.25) = 0
]


@pytest.mark.parametrize("body, expected", HAND)
def test_milp_hand_cases(body, expected):
    doc = spec(body)
    sig = {"x": X, "y": Y}
    ref = reference(doc, sig)
    assert ref[0] == pytest.approx(expected) if math.isfinite(expected) else ref[0] == expected
    assert_same(fixed(doc, sig), ref)


def test_since_and_once_at_the_end():
    doc = spec("(x >= -1) since[1, 3] (y >= 2)")
    sig = {"x": X, "y": Y}
    assert_same(fixed(doc, sig), reference(doc, sig))
    doc = spec("once[0, inf] (y >= 2) and historically[1, 2] (x <= 3)")
    assert_same(fixed(doc, sig), reference(doc, sig))


def test_per_sample_resolves_are_not_warm_started():
    """Found by hypothesis: re-solving the per-sample MILP (a Parameter objective) with cvxpy's default
    HiGHS warm start returned the previous sample's solution as optimal (-0.7 instead of 0.3)."""
    doc = spec("not ((not (x >= 0.3)) and (always[0, 4] (x >= 0.3)))")
    sig = {"x": np.array([0, 0, 0, 0, 0, 1.0]), "y": np.zeros(6)}
    assert_same(fixed(doc, sig, fixed_bounds="range", windows="vanherk"), reference(doc, sig))


def test_milp_with_variables_is_exact_at_the_optimum():
    """The expression API: pin the signals ourselves, maximise rho, compare with the monitor."""
    doc = spec("always[0, 2] (eventually[0, 3] ((x >= 0.3) or (y <= -0.5)))")
    x, y = cp.Variable(6), cp.Variable(6)
    enc = robustness(backend(), doc, "s", {"x": x, "y": y}, 1.0, encoding="milp", bounds={"x": (-3, 3), "y": (-3, 3)})
    enc.problem(constraints=[x == X, y == Y]).solve(solver=cp.HIGHS, mip_rel_gap=0)
    assert float(enc.rho.value) == pytest.approx(reference(doc, {"x": X, "y": Y})[0], abs=TOL)
    assert enc.stats.binaries > 0 and enc.stats.constraints > 0


@pytest.mark.parametrize("bound, senses", [("lower", [cp.Maximize]), ("upper", [cp.Minimize]),
                                           ("exact", [cp.Maximize, cp.Minimize])])
def test_bounds_upper_and_exact(bound, senses):
    """``upper``: the minimum of rho is the robustness (falsification); ``exact``: rho is pinned."""
    doc = spec("(eventually[0, 3] (x >= 0.3) and not always[1, 2] (y <= -0.5)) iff (x <= 1)")
    x, y = cp.Variable(6), cp.Variable(6)
    enc = robustness(backend(), doc, "s", {"x": x, "y": y}, 1.0, bound=bound, bounds={"x": (-3, 3), "y": (-3, 3)})
    expected = reference(doc, {"x": X, "y": Y})[0]
    for sense in senses:
        cp.Problem(sense(enc.rho), [*enc.constraints, x == X, y == Y]).solve(solver=cp.HIGHS, mip_rel_gap=0)
        assert float(enc.rho.value) == pytest.approx(expected, abs=TOL)


def test_milp_synthesis_small():
    doc = stlc.loads("signal x\nspec reach = eventually[0, 3] (x >= 1)")
    x = cp.Variable(4, bounds=[-2, 2])
    enc = doc.robustness("reach", {"x": x}, dt=1.0, backend="cvxpy", encoding="milp")
    enc.problem(constraints=[x <= 1.5]).solve(solver=cp.HIGHS)
    assert float(enc.rho.value) == pytest.approx(0.5)


# ---------------------------------------------------------------------------- hypothesis (MILP)

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ATOMS = ["x >= 0.3", "y <= 0.2", "x - y >= -0.1", "2 * x + y <= 0.5", "true", "false"]
UNARY = ["always", "eventually", "historically", "once"]
BINARY = ["until", "since"]


@st.composite
def intervals(draw):
    lo = draw(st.integers(0, 3))
    if draw(st.booleans()) and draw(st.booleans()):
        return f"[{lo}, inf]"
    return f"[{lo}, {lo + draw(st.integers(0, 6))}]"


def formulas(depth=3):
    leaf = st.sampled_from(ATOMS)
    if depth == 0:
        return leaf
    sub = formulas(depth - 1)
    return st.one_of(
        leaf,
        sub.map(lambda f: f"not ({f})"),
        st.tuples(sub, sub).map(lambda p: f"({p[0]}) and ({p[1]})"),
        st.tuples(sub, sub, sub).map(lambda p: f"({p[0]}) or ({p[1]}) or ({p[2]})"),
        st.tuples(sub, sub).map(lambda p: f"({p[0]}) implies ({p[1]})"),
        st.tuples(sub, sub).map(lambda p: f"({p[0]}) iff ({p[1]})"),
        st.tuples(st.sampled_from(UNARY), intervals(), sub).map(lambda p: f"{p[0]}{p[1]} ({p[2]})"),
        st.tuples(sub, st.sampled_from(BINARY), intervals(), sub).map(lambda p: f"({p[0]}) {p[1]}{p[2]} ({p[3]})"),
    )


values = st.floats(-1, 1, allow_nan=False).map(lambda v: round(v, 2))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(body=formulas(), n=st.integers(1, 12), data=st.data(),
       windows=st.sampled_from(["auto", "direct", "vanherk"]))
def test_milp_matches_monitor_on_random_formulas(body, n, data, windows):
    doc = spec(body)
    sig = {"x": np.array(data.draw(st.lists(values, min_size=n, max_size=n))),
           "y": np.array(data.draw(st.lists(values, min_size=n, max_size=n)))}
    assert_same(fixed(doc, sig, windows=windows), reference(doc, sig))


# ---------------------------------------------------------------------------- the LP (concave fragment)

CONCAVE = [
    "always[0, 3] (x >= -0.5)",
    "(x >= 0.2) and historically[0, 2] (y <= 1)",
    "not ((x >= 1) or eventually[1, 3] (y >= 2))",
    "always[0, 2] ((x >= 0) iff (y <= 0.5))",
    "not (eventually[0, inf] (x >= 2)) and always[1, 4] (x + y >= -3)",
    "always[0, 2] ((x >= -1) or true)",
]


@pytest.mark.parametrize("body", CONCAVE)
def test_lp_equals_monitor_on_fixed_signals(body):
    doc = spec(body)
    sig = {"x": X, "y": Y}
    ref = reference(doc, sig)
    assert_same(fixed(doc, sig, encoding="lp"), ref)
    # and through the expression API: an LP (no binaries) whose optimum is the robustness at t = 0
    x, y = cp.Variable(6), cp.Variable(6)
    enc = robustness(backend(), doc, "s", {"x": x, "y": y}, 1.0, encoding="lp", check_horizon=False)
    assert enc.binaries is None and enc.stats.binaries == 0
    if isinstance(enc.rho, float):
        assert enc.rho == ref[0]
        return
    problem = enc.problem(constraints=[x == X, y == Y])
    problem.solve(solver=cp.CLARABEL)
    assert problem.is_dcp() and not problem.is_mixed_integer()
    assert float(enc.rho.value) == pytest.approx(ref[0], abs=1e-6)


def concave_formulas(depth=3):
    """The LP fragment: every needed bound is a hypograph (negations push the maxima down to atoms)."""
    atom = st.sampled_from(ATOMS[:4])
    if depth == 0:
        return atom
    sub = concave_formulas(depth - 1)
    convex_of_atoms = st.one_of(
        st.tuples(atom, atom).map(lambda p: f"({p[0]}) or ({p[1]})"),
        st.tuples(st.sampled_from(["eventually", "once"]), intervals(), atom).map(lambda p: f"{p[0]}{p[1]} ({p[2]})"))
    return st.one_of(
        atom,
        convex_of_atoms.map(lambda f: f"not ({f})"),
        st.tuples(sub, sub).map(lambda p: f"({p[0]}) and ({p[1]})"),
        st.tuples(atom, atom).map(lambda p: f"({p[0]}) iff ({p[1]})"),
        st.tuples(st.sampled_from(["always", "historically"]), intervals(), sub).map(
            lambda p: f"{p[0]}{p[1]} ({p[2]})"),
    )


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(body=concave_formulas(), n=st.integers(1, 10), data=st.data())
def test_lp_matches_monitor_on_random_concave_formulas(body, n, data):
    doc = spec(body)
    sig = {"x": np.array(data.draw(st.lists(values, min_size=n, max_size=n))),
           "y": np.array(data.draw(st.lists(values, min_size=n, max_size=n)))}
    assert_same(fixed(doc, sig, encoding="lp"), reference(doc, sig))


@pytest.mark.filterwarnings("ignore:You are solving a parameterized problem that is not DPP")
def test_lp_or_over_parameters_is_allowed():
    """A maximum of constants (cvxpy Parameters) stays convex: the LP accepts it."""
    doc = spec("always[0, 2] ((x >= 0) and ((c >= 0.5) or (d >= 0)))", "x", "param c = 0\nparam d = 0\n")
    x = cp.Variable(3)
    c, d = cp.Parameter(value=2.0), cp.Parameter(value=-1.0)
    enc = robustness(backend(), doc, "s", {"x": x}, 1.0, encoding="lp", params={"c": c, "d": d})
    enc.problem(constraints=[x == np.array([3.0, 4.0, 5.0])]).solve(solver=cp.HIGHS)
    assert float(enc.rho.value) == pytest.approx(1.5)


# ---------------------------------------------------------------------------- E510 with spans


def offending(body, encoding="lp", signals=None):
    doc = spec(body)
    sig = signals or {"x": cp.Variable(5), "y": cp.Variable(5)}
    with pytest.raises(BackendError) as err:
        robustness(backend(), doc, "s", sig, 1.0, encoding=encoding, check_horizon=False)
    d = err.value.diagnostics[0]
    assert d.code == "E510"
    text = doc.sources["<string>"]
    return d, text[d.span.start:d.span.end]


def test_lp_blames_the_smallest_disjunction():
    d, text = offending("always[0, 2] ((x >= 0) and ((y >= 0) or (x <= 1)))")
    assert text == "(y >= 0) or (x <= 1)"
    assert d.span.line == 2 and "encoding='milp'" in d.help and "'or'" in d.message


def test_lp_blames_an_eventually_inside_a_conjunction():
    d, text = offending("(x >= 0) and eventually[1, 3] (y >= 1)")
    assert text == "eventually[1, 3] (y >= 1)"


def test_lp_negated_conjunction_is_blamed_with_the_reason():
    d, text = offending("(x >= 0) and not (always[0, 2] (y >= 1))")
    assert text == "always[0, 2] (y >= 1)" and "negation" in d.message


def test_lp_until_is_blamed():
    d, text = offending("always[0, 1] ((x >= 0) until[0, 2] (y >= 1))")
    assert text == "(x >= 0) until[0, 2] (y >= 1)"


def test_non_affine_predicate_is_blamed_in_both_encodings():
    for encoding in ("lp", "milp"):
        d, text = offending("always[0, 2] ((x >= 0) and (x ^ 2 + y <= 1))", encoding)
        assert text == "x ^ 2 + y <= 1"
        assert "not affine" in d.message and "x ^ 2" in d.message


def test_milp_accepts_what_the_lp_refuses():
    doc = spec("(x >= 0) and eventually[1, 3] (y >= 1)")
    enc = robustness(backend(), doc, "s", {"x": cp.Variable(4), "y": cp.Variable(4)}, 1.0)
    assert enc.stats.binaries > 0


# ---------------------------------------------------------------------------- memo and counts


def test_memo_shares_the_unrolled_subformulas():
    """``always[0,3] eventually[0,2] (x >= 0 or y >= 0)`` on N = 6, direct windows, unknown bounds.

    By hand: the root is a hypograph over E(0..3): 1 variable, 4 rows. Each E(k) is a 3-way max:
    1 variable, 3 binaries, 3 rows and 1 equality (4 of them). Each O(j) = or of two atoms is a 2-way max:
    1 variable, 1 binary, 2 rows. With the memo O(0..5) is encoded once each (6); without it, once per
    use in the windows (4 x 3 = 12).
    """
    doc = spec("always[0, 3] (eventually[0, 2] ((x >= 0) or (y >= 0)))")
    formula = doc.discretised("s", 1.0)
    sig = {"x": cp.Variable(6), "y": cp.Variable(6)}
    memo = encode(formula, sig, windows="direct").stats
    none = encode(formula, sig, windows="direct", memo=False).stats
    assert (memo.variables, memo.binaries, memo.constraints) == (1 + 4 + 6 + 12 + 6, 12 + 6, 4 + 16 + 12)
    assert (none.variables, none.binaries, none.constraints) == (1 + 4 + 12 + 12 + 12, 12 + 12, 4 + 16 + 24)


def test_van_herk_windows_need_fewer_binaries_than_direct_ones():
    doc = spec("always[0, 20] (eventually[0, 10] (x >= 0))", "x")
    formula = doc.discretised("s", 1.0)
    sig = {"x": cp.Variable(31)}
    direct = encode(formula, sig, windows="direct").stats
    vh = encode(formula, sig, windows="vanherk").stats
    assert direct.binaries == 21 * 11
    assert vh.binaries < direct.binaries / 2


def test_tight_bounds_drop_arguments_that_never_decide():
    doc = spec("(x >= 0) or (y >= 10)")
    formula = doc.discretised("s", 1.0)
    sig = {"x": cp.Variable(1), "y": cp.Variable(1)}
    loose = encode(formula, sig).stats
    tight = encode(formula, sig, bounds={"x": (-1, 1), "y": (-1, 1)}).stats   # y - 10 <= -9 < x's lo
    assert loose.binaries == 1 and tight.binaries == 0


# ---------------------------------------------------------------------------- CLI cross-check and example


def test_stlc_check_backend_cvxpy(tmp_path, capsys):
    from stlc.cli import main

    spec_file = tmp_path / "box.stl"
    spec_file.write_text("signal x, y\nspec stay = always[0, 1] (x >= 0 and x <= 5)\n"
                         "spec visit = eventually[0, 2] (y >= 3 or x >= 4.4)\n")
    reports = {}
    for name in ("numpy", "cvxpy"):
        main(["check", str(spec_file), str(ROOT / "examples" / "reach_avoid.csv"), "--backend", name, "--json",
              "--signal"])
        reports[name] = json.loads(capsys.readouterr().out)
    for a, b in zip(reports["numpy"]["results"], reports["cvxpy"]["results"]):
        np.testing.assert_allclose(b["signal"], a["signal"], atol=TOL)


def test_double_integrator_example_solves_and_rechecks(tmp_path):
    path = ROOT / "examples" / "double_integrator.py"
    module_spec = importlib.util.spec_from_file_location("double_integrator_example", path)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[module_spec.name] = module   # dataclasses look their module up
    module_spec.loader.exec_module(module)
    result = module.solve()
    assert result.rho_monitor > 0
    assert abs(result.rho_solver - result.rho_monitor) <= TOL
    png = module.plot(result, str(tmp_path / "di.png"))
    assert Path(png).stat().st_size > 1000
