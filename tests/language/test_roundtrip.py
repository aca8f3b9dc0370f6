"""Hypothesis round trip: for random surface formulas built with stlc.ir the way the parser builds them,
``parse_formula(print_formula(phi)) == phi`` (spans are excluded from equality)."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlc import ir
from stlc.printer import print_formula
from stlc.syntax import parse_formula

NAMES = ["x", "y", "p", "w", "v_max", "_a", "G0", "untiL", "ifff", "nott", "always_x", "Fx"]
FUNCS = ["abs", "min", "max", "sqrt", "in_box", "f"]
NUMBERS = st.one_of(st.integers(0, 1000).map(float),
                    st.floats(min_value=0, max_value=1e20, allow_nan=False, allow_infinity=False),
                    st.sampled_from([0.5, 0.1, 1e-6, 2.5e-8, 1e15, 1e16, 123456.789]))


def terms():
    leaves = st.one_of(NUMBERS.map(ir.Const), st.sampled_from(NAMES).map(ir.Name))

    def extend(inner):
        return st.one_of(
            st.builds(ir.Neg, inner),
            st.builds(ir.BinOp, st.sampled_from(["+", "-", "*", "/"]), inner, inner),
            st.builds(lambda b, e: ir.Apply("^", (b, e)), inner, inner),
            st.builds(lambda f, args: ir.Apply(f, tuple(args)), st.sampled_from(FUNCS),
                      st.lists(inner, min_size=1, max_size=3)),
        )

    return st.recursive(leaves, extend, max_leaves=5)


def bounds():
    return st.one_of(NUMBERS.map(ir.Const), st.sampled_from(["w", "t_lo"]).map(ir.Name),
                     st.builds(ir.BinOp, st.just("*"), st.just(ir.Const(2.0)), st.just(ir.Name("w"))))


def intervals():
    return st.one_of(
        st.just(ir.Interval(ir.Const(0.0), None)),       # what the parser builds for an omitted interval
        st.builds(ir.Interval, bounds(), st.one_of(st.none(), bounds())),
    )


UNARY = [ir.Always, ir.Eventually, ir.Historically, ir.Once]
BINARY = [ir.Until, ir.Since]


def formulas():
    compare = st.builds(ir.Compare, st.sampled_from(["<", "<=", ">", ">="]), terms(), terms())
    leaves = st.one_of(compare, compare, st.builds(ir.BoolConst, st.booleans()), st.sampled_from(["ok", "safe"]).map(ir.Name))

    def extend(inner):
        return st.one_of(
            st.builds(ir.Not, inner),
            st.builds(lambda a, b: ir.And((a, b)), inner, inner),
            st.builds(lambda a, b: ir.Or((a, b)), inner, inner),
            st.builds(ir.Implies, inner, inner),
            st.builds(ir.Iff, inner, inner),
            st.builds(lambda cls, f, iv: cls(f, iv), st.sampled_from(UNARY), inner, intervals()),
            st.builds(lambda cls, f, g, iv: cls(f, g, iv), st.sampled_from(BINARY), inner, inner, intervals()),
            st.builds(lambda f, args: ir.Apply(f, tuple(args)), st.sampled_from(["in_box", "within"]),
                      st.lists(st.one_of(inner, terms()), min_size=1, max_size=3)),
        )

    return st.recursive(leaves, extend, max_leaves=8)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas())
def test_parse_print_roundtrip_formulas(phi):
    text = print_formula(phi)
    assert parse_formula(text) == phi, text


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(terms())
def test_parse_print_roundtrip_terms(term):
    text = print_formula(term)
    assert parse_formula(text) == term, text


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formulas())
def test_print_is_idempotent(phi):
    text = print_formula(phi)
    assert print_formula(parse_formula(text)) == text


@pytest.mark.parametrize("text,canonical", [
    ("G[0,1]x>0", "always[0, 1] (x > 0)"),
    ("F x > 0", "eventually (x > 0)"),
    ("a > 0 U[0, 2] b > 0", "(a > 0) until[0, 2] (b > 0)"),
    ("x > 0 S y > 0", "(x > 0) since (y > 0)"),
    ("H[0,inf] x > 0", "historically (x > 0)"),
    ("O[1, inf] x > 0", "once[1, inf] (x > 0)"),
    ("x - (y - z) >= 0", "x - (y - z) >= 0"),
    ("(x - y) - z >= 0", "x - y - z >= 0"),
    ("-x ^ 2 >= 0", "-x ^ 2 >= 0"),
    ("(-x) ^ 2 >= 0", "(-x) ^ 2 >= 0"),
    ("x ^ -1 >= 0", "x ^ -1 >= 0"),
    ("(x ^ 2) ^ 3 >= 0", "(x ^ 2) ^ 3 >= 0"),
    ("a implies (b implies c)", "a implies b implies c"),
    ("(a implies b) implies c", "(a implies b) implies c"),
    ("(a iff b) iff c", "a iff b iff c"),
    ("a and (b or c)", "a and (b or c)"),
    ("not (a and b)", "not (a and b)"),
    ("always (a until b)", "always (a until b)"),
    ("x>=1.50", "x >= 1.5"),
    ("x >= 1e3", "x >= 1000"),
    ("x >= .5e-7", "x >= 5e-08"),
])
def test_canonical_spelling(text, canonical):
    assert print_formula(parse_formula(text)) == canonical
    assert parse_formula(canonical) == parse_formula(text)


def test_spans_are_excluded_from_equality_and_hashing():
    a = parse_formula("always[0, 1] (x > 0)")
    b = parse_formula("   always [0,1](x>0)")
    assert a == b and hash(a) == hash(b) and a.span != b.span


from naive_monitor import strategies as _naive_strategies, to_stlc as _to_stlc  # noqa: E402

_, _core_formulas, _ = _naive_strategies()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_core_formulas())
def test_printed_core_formula_elaborates_back_to_itself(formula):
    # `stlc compile` prints the core formula; reading that text back must give the same core formula.
    import stlc

    doc = stlc.loads(f"signal x, y, z\nspec phi = {_to_stlc(formula)}\n")
    core = doc.formula("phi")
    text = print_formula(core)
    again = stlc.loads(f"signal x, y, z\nspec phi = {text}\n").formula("phi")
    assert again == core, text


def test_implies_with_a_constant_lhs_folds():
    # B19: `true implies p` kept Not(BoolConst(True)); `not true or p` folds it to false.
    import stlc

    a = stlc.loads("signal x\nspec phi = true implies x > 0\n").formula("phi")
    b = stlc.loads("signal x\nspec phi = not true or x > 0\n").formula("phi")
    assert a == b
