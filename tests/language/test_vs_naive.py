"""Differential tests: the numpy monitor against the naive O(n*w) monitor of naive_monitor.py,
under Standard and LogSumExp, plus the log-sum-exp bounds (softmin <= min <= softmin + log(m)/k)."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stlc
from naive_monitor import SIGNALS, LogSumExpAgg, StandardAgg, assert_close, evaluate, strategies, to_stlc

_terms, _formulas, _traces = strategies()
FAST = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def stlc_robustness(formula, trace, dt, semantics=stlc.Standard()):
    doc = stlc.loads(f"signal {', '.join(SIGNALS)}\nspec phi = {to_stlc(formula, dt)}\n")
    return doc.robustness("phi", trace, dt, semantics=semantics, check_horizon=False)


@FAST
@given(_formulas(), _traces(), st.sampled_from([1.0, 0.1, 0.25, 0.02]))
def test_standard_equals_naive(formula, trace, dt):
    # dt != 1 also exercises discretisation of bounds written in seconds (0.1 * 3 = 0.30000000000000004 ...).
    expected = evaluate(formula, trace, len(trace["x"]), StandardAgg)
    with np.errstate(all="ignore"):
        actual = stlc_robustness(formula, trace, dt)
    assert_close(actual, expected, 1e-9, context=to_stlc(formula, dt))


@FAST
@given(_formulas(), _traces(), st.sampled_from([0.5, 2.0, 10.0]))
def test_logsumexp_equals_naive(formula, trace, k):
    expected = evaluate(formula, trace, len(trace["x"]), LogSumExpAgg(k))
    with np.errstate(all="ignore"):
        actual = stlc_robustness(formula, trace, 1.0, stlc.LogSumExp(k))
    assert_close(actual, expected, 1e-7, context=f"k={k}: {to_stlc(formula)}")


def test_logsumexp_iff_of_equal_infinities_is_not_nan():
    # Bug B4: LogSumExp.iff computes inf - inf.
    doc = stlc.loads("signal x\nspec q = always[1, 1] (x > 0) iff always[1, 1] (x > 0)\n")
    rho = doc.robustness("q", {"x": [1.0, 2.0]}, 1.0, semantics=stlc.LogSumExp(2.0), check_horizon=False)
    assert not np.isnan(rho).any(), rho


windows = st.tuples(st.integers(0, 3), st.integers(0, 6))


@FAST
@given(_traces(min_n=1, max_n=20), windows, st.sampled_from([0.5, 1.0, 5.0, 50.0]),
       st.sampled_from(["always", "eventually", "historically", "once"]))
def test_logsumexp_window_bounds(trace, window, k, op):
    lo, width = window
    hi = lo + width
    text = f"signal x, y, z\nspec phi = {op}[{lo}, {hi}] (x > 0)\n"
    doc = stlc.loads(text)
    smooth = doc.robustness("phi", trace, 1.0, semantics=stlc.LogSumExp(k), check_horizon=False)
    exact = doc.robustness("phi", trace, 1.0, check_horizon=False)
    n = len(trace["x"])
    for i in range(n):
        window_size = len([j for j in (range(i + lo, i + hi + 1) if op in ("always", "eventually")
                                       else range(i - hi, i - lo + 1)) if 0 <= j < n])
        if window_size == 0:
            assert smooth[i] == exact[i] and math.isinf(exact[i])
            continue
        slack = math.log(window_size) / k + 1e-9 * max(1, abs(exact[i]))
        if op in ("always", "historically"):      # softmin: min - log(m)/k <= softmin <= min
            assert exact[i] - slack <= smooth[i] <= exact[i] + 1e-9 * max(1, abs(exact[i])), (i, smooth, exact)
        else:                                     # softmax: max <= softmax <= max + log(m)/k
            assert exact[i] - 1e-9 * max(1, abs(exact[i])) <= smooth[i] <= exact[i] + slack, (i, smooth, exact)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(), _traces(min_n=2))
def test_logsumexp_is_a_consistent_pair(formula, trace):
    # min_k(x) = -max_k(-x): not(always not f) == eventually f, and not(f and g) == (not f) or (not g).
    k = 3.0
    body = to_stlc(formula)
    doc = stlc.loads(f"signal x, y, z\nspec a = not always[0, 2] not {body}\nspec b = eventually[0, 2] {body}\n"
                     f"spec c = not ({body} and x > 0)\nspec d = (not {body}) or not (x > 0)\n")
    sem = stlc.LogSumExp(k)
    with np.errstate(all="ignore"):
        r = {s: doc.robustness(s, trace, 1.0, semantics=sem, check_horizon=False) for s in "abcd"}
    assert_close(r["a"], r["b"], 1e-9, context=body)
    assert_close(r["c"], r["d"], 1e-9, context=body)


@FAST
@given(_formulas(max_leaves=4), _traces(min_n=2))
def test_logsumexp_tends_to_standard(formula, trace):
    # Each smooth aggregation is within log(m)/k of the exact one and the connectives are 1- (iff: 2-)
    # Lipschitz, so |LSE_k - standard| <= C log(n) / k for a small formula; with k = 1e6 it must be tiny.
    k = 1e6
    with np.errstate(all="ignore"):
        smooth = stlc_robustness(formula, trace, 1.0, stlc.LogSumExp(k))
        exact = stlc_robustness(formula, trace, 1.0)
    bound = 20 * math.log(len(trace["x"]) + 2) / k
    for s, e in zip(smooth, exact):
        if math.isinf(e):
            assert s == e
        else:
            assert abs(s - e) <= bound + 1e-9 * max(1, abs(e)), (s, e, to_stlc(formula))
