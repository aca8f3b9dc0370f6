"""Property tests: the numpy monitor against rtamt's discrete-time offline semantics.

Random formulas (naive_monitor.strategies) are rendered to both languages and evaluated on random
traces with integer time stamps (rtamt's default: unit 's', sampling period 1 s), so stlc's dt = 1.
The values must agree at every sample to 1e-9.

Known, documented differences (genuine, not bugs of stlc), kept out of the generator:
* rtamt's parser has no interval ``[a, inf)`` with ``a > 0`` ("Bound inf not declared", or "Bound None
  not declared" for until/since); only ``[0, inf)`` is written, as the bare operator.
* ``iff`` of two equal infinities: rtamt computes ``-|inf - inf|`` = NaN (e.g. ``once[1,1] p iff
  once[1,1] p`` at sample 0, where both windows are empty: -inf and -inf); stlc defines it as 0
  (stlc/semantics.py). rtamt's NaN then propagates through and/or/windows (Python's ``min(nan, -1)``
  is nan), so samples where rtamt gives NaN are not compared (stlc must give a number there), and
  ``test_iff_of_equal_infinities_rtamt_nan_stlc_zero`` pins the difference. Found by a 3000-example run.
* rtamt 0.4.10 crashes on a one-sample trace (``UnboundLocalError: duration`` in evaluate), so traces
  have at least two samples here; one-sample traces are in the conformance table.
* rtamt has no unary minus, ``/`` between terms needs care, no ``true``/``false`` literals: those are
  covered by the naive reference monitor (test_vs_naive.py) and the conformance table instead.
"""

import math

import pytest
from hypothesis import HealthCheck, given, settings

rtamt = pytest.importorskip("rtamt")

import stlc
from naive_monitor import SIGNALS, assert_close, strategies, to_rtamt, to_stlc

_terms, _formulas, _traces = strategies()


def rtamt_robustness(formula, trace):
    spec = rtamt.StlDiscreteTimeSpecification()
    for s in SIGNALS:
        spec.declare_var(s, "float")
    spec.spec = to_rtamt(formula)
    spec.parse()
    n = len(trace["x"])
    data = {"time": list(range(n)), **{s: list(map(float, v)) for s, v in trace.items()}}
    return [float(v) for _, v in spec.evaluate(data)]


def stlc_robustness(formula, trace, dt=1.0):
    doc = stlc.loads(f"signal {', '.join(SIGNALS)}\nspec phi = {to_stlc(formula, dt)}\n")
    return doc.robustness("phi", trace, dt, check_horizon=False)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(rtamt=True), _traces(min_n=2))
def test_numpy_monitor_equals_rtamt(formula, trace):
    expected = rtamt_robustness(formula, trace)
    actual = stlc_robustness(formula, trace)
    keep = [k for k, e in enumerate(expected) if not math.isnan(e)]   # rtamt's iff NaN, see above
    assert not any(math.isnan(a) for a in actual)
    assert_close([actual[k] for k in keep], [expected[k] for k in keep], 1e-9, context=to_stlc(formula))


def test_iff_of_equal_infinities_rtamt_nan_stlc_zero():
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.spec = "(once[1,1](x < 0)) iff (once[1,1](x < 0))"
    spec.parse()
    theirs = [v for _, v in spec.evaluate({"time": [0, 1], "x": [-3.0, -3.0]})]
    assert math.isnan(theirs[0]) and theirs[1] == 0          # rtamt: NaN at the empty window
    doc = stlc.loads("signal x\nspec phi = once[1, 1] (x < 0) iff once[1, 1] (x < 0)\n")
    assert list(doc.robustness("phi", {"x": [-3.0, -3.0]}, 1.0)) == [0.0, 0.0]


@pytest.mark.parametrize("text", [
    "always[1,3]((x >= 0.5))", "eventually[2,2]((x < 0))", "historically[1,3]((x > 1))", "once[2,4]((y <= 0))",
    "((x >= 0) until[1,3] (y >= 1))", "((x >= 0) since[2,3] (y >= 1))", "((x >= 0) until (y >= 1))",
    "((x >= 0) since (y >= 1))", "always((x >= 0) -> eventually[0,2]((y >= 1)))",
    "((x >= 0) iff (eventually[1,1]((y >= 0))))",
])
def test_fixed_formulas_equal_rtamt(text):
    # Hand-picked formulas with a > 0 bounds and clipped windows at both ends, on one fixed trace.
    trace = {"x": [1.0, -2.0, 3.0, 0.5, -1.0, 2.0, 0.0], "y": [2.0, 0.0, -1.0, 4.0, 1.0, -3.0, 1.5],
             "z": [0.0] * 7}
    spec = rtamt.StlDiscreteTimeSpecification()
    for s in SIGNALS:
        spec.declare_var(s, "float")
    spec.spec = text
    spec.parse()
    expected = [v for _, v in spec.evaluate({"time": list(range(7)), **trace})]
    stl_text = text.replace("->", "implies")
    stl_text = stl_text.replace("always(", "always (")
    doc = stlc.loads(f"signal x, y, z\nspec phi = {stl_text}\n")
    assert_close(doc.robustness("phi", trace, 1.0, check_horizon=False), expected, 1e-9, context=text)


def test_rtamt_with_a_real_sampling_period_in_milliseconds():
    # rtamt with a 100 ms period and bounds in ms, against stlc at dt = 0.1 s with bounds in seconds.
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.set_sampling_period(100, "ms", 0.1)
    spec.unit = "ms"
    spec.spec = ("((x >= 0) until[100ms,300ms] (y >= 1)) and always[0ms,200ms](historically[100ms,200ms](x >= -1)) "
                 "and ((x >= 1) since[0ms,200ms] (y >= 0))")
    spec.parse()
    x = [1.0, -1, 2, 3, -2, 1, 0.5, 2, 2]
    y = [-1.0, -2, 3, -1, 2, 0, 1.5, -1, 0]
    expected = [v for _, v in spec.evaluate({"time": [100 * k for k in range(9)], "x": x, "y": y})]
    doc = stlc.loads("signal x, y\nspec p = ((x >= 0) until[0.1, 0.3] (y >= 1)) and always[0, 0.2] "
                     "historically[0.1, 0.2] (x >= -1) and ((x >= 1) since[0, 0.2] (y >= 0))\n")
    assert_close(doc.robustness("p", {"x": x, "y": y}, 0.1, check_horizon=False), expected, 1e-9)
