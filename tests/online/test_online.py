"""The online monitor (stlc.online) against the offline numpy reference monitor.

Streaming a whole trace and finishing must give the offline signal at every sample (tail included), on
the hand-computed conformance table and on random formulas and traces; each value must become final at
the documented latency (the spec's horizon); unbounded future operators are rejected (E601), bad time
stamps too (E602); the memory of every temporal node stays bounded by its window.
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stlc
from conformance import LOGSUMEXP, check_row, conformance_params, load_row
from naive_monitor import BINARY, SIGNALS, UNARY, strategies, to_stlc
from stlc import ir
from stlc.diagnostics import TraceError
from stlc.online import OnlineMonitor, ViolationWatch, early_stop, stream_signal

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_terms, _formulas, _traces = strategies()


# --------------------------------------------------------------------------- helpers

def has_unbounded_future(f: ir.Node) -> bool:
    if isinstance(f, ir.Temporal) and f.future and f.interval.hi is None:
        return True
    return any(has_unbounded_future(c) for c in f.children() if isinstance(c, ir.Formula))


def has_until(f: ir.Node) -> bool:
    return isinstance(f, ir.Until) or any(has_until(c) for c in f.children() if isinstance(c, ir.Formula))


def online_form(f, smooth: bool = False):
    """A random formula (naive_monitor's tuples) made online-monitorable: unbounded future operators get
    an upper bound; under a smooth semantics ``until`` becomes ``since`` (rejected online, E603)."""
    op = f[0]
    if op in UNARY or op in BINARY:
        lo, hi = f[1], f[2]
        if smooth and op == "until":
            op = "since"
        if op in ("always", "eventually", "until") and hi is None:
            hi = lo + 2
        return (op, lo, hi, *(online_form(x, smooth) for x in f[3:]))
    if op == "not":
        return ("not", online_form(f[1], smooth))
    if op in ("and", "or", "implies", "iff"):
        return (op, online_form(f[1], smooth), online_form(f[2], smooth))
    return f


def doc_of(formula_text: str) -> stlc.Document:
    return stlc.loads(f"signal {', '.join(SIGNALS)}\nspec phi = {formula_text}\n")


def assert_same(actual, expected, tol=1e-12, context=""):
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, (context, actual.shape, expected.shape)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=tol, err_msg=context)


def stream_by_updates(doc, name, trace, dt, semantics=stlc.Standard()):
    """Stream with the public per-sample API, recording when each value became final."""
    mon = doc.online(name, dt, semantics=semantics)
    n = len(next(iter(trace.values())))
    got, final_at = {}, {}
    for j in range(n):
        for t, v in mon.update(j * dt, {s: float(trace[s][j]) for s in mon.signals}):
            k = round(t / dt)
            assert abs(t - k * dt) < 1e-9
            got[k] = v
            final_at[k] = j
    for t, v in mon.finish():
        got[round(t / dt)] = v
    assert sorted(got) == list(range(n))
    return mon, np.array([got[k] for k in range(n)]), final_at


# --------------------------------------------------------------------------- the conformance table

@pytest.mark.parametrize("row", conformance_params())
def test_online_conforms(row):
    doc = load_row(row)
    if has_unbounded_future(doc.formula(row.spec)):
        with pytest.raises(stlc.SpecError) as exc:
            doc.online(row.spec, row.dt)
        assert "E601" in exc.value.codes
        return
    check_row(row, lambda d, name, signals, dt: stream_signal(d, name, signals, dt, check_horizon=False), tol=1e-12)
    check_row(row, lambda d, name, signals, dt: stream_by_updates(d, name, signals, dt)[1], tol=1e-12)


@pytest.mark.parametrize("row,k", [pytest.param(r, k, id=r.name) for r, k in LOGSUMEXP])
def test_online_conforms_logsumexp(row, k):
    doc = load_row(row)
    sem = stlc.LogSumExp(k)
    if has_unbounded_future(doc.formula(row.spec)):
        pytest.skip("unbounded future: rejected online (tested elsewhere)")
    check_row(row, lambda d, name, signals, dt: stream_signal(d, name, signals, dt, sem, check_horizon=False))


# --------------------------------------------------------------------------- random formulas and traces

@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(max_leaves=6), _traces(1, 40), st.sampled_from([1.0, 0.1, 0.25]))
def test_stream_equals_offline_everywhere(formula, trace, dt):
    text = to_stlc(online_form(formula), dt)
    doc = doc_of(text)
    offline = doc.robustness("phi", trace, dt, check_horizon=False)
    assert_same(stream_signal(doc, "phi", trace, dt, check_horizon=False), offline, context=text)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(max_leaves=6), _traces(1, 40), st.sampled_from([1.0, 0.25]))
def test_realtime_stream_equals_offline_everywhere(formula, trace, dt):
    text = to_stlc(online_form(formula), dt)
    doc = doc_of(text)
    offline = doc.robustness("phi", trace, dt, check_horizon=False)
    assert_same(stream_signal(doc, "phi", trace, dt, check_horizon=False, realtime=True), offline, context=text)
    sem = stlc.LogSumExp(1.0)
    smooth = doc_of(to_stlc(online_form(formula, smooth=True), dt))
    np.testing.assert_allclose(
        stream_signal(smooth, "phi", trace, dt, sem, check_horizon=False, realtime=True),
        smooth.robustness("phi", trace, dt, semantics=sem, check_horizon=False),
        rtol=1e-9, atol=1e-9, equal_nan=True, err_msg=text)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(max_leaves=5), _traces(1, 30))
def test_values_become_final_at_the_documented_latency(formula, trace):
    text = to_stlc(online_form(formula), 1.0)
    doc = doc_of(text)
    offline = doc.robustness("phi", trace, 1.0, check_horizon=False)
    mon, streamed, final_at = stream_by_updates(doc, "phi", trace, 1.0)
    assert_same(streamed, offline, context=text)
    assert mon.latency == doc.horizon("phi", 1.0)
    n = len(trace["x"])
    # every value whose window lies inside the trace is returned by the update of sample k + latency
    assert final_at == {k: k + mon.latency for k in range(n - mon.latency)}


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(max_leaves=5), _traces(1, 30), st.sampled_from([0.5, 2.0]))
def test_logsumexp_stream_equals_offline(formula, trace, k):
    f = online_form(formula, smooth=True)
    text = to_stlc(f, 1.0)
    doc = doc_of(text)
    sem = stlc.LogSumExp(k)
    offline = doc.robustness("phi", trace, 1.0, semantics=sem, check_horizon=False)
    online = stream_signal(doc, "phi", trace, 1.0, sem, check_horizon=False)
    assert online.shape == offline.shape
    # (a smooth iff of two equal infinities is NaN offline and online alike)
    np.testing.assert_allclose(online, offline, rtol=1e-9, atol=1e-9, equal_nan=True, err_msg=text)


@pytest.mark.parametrize("text", [
    "(x > 0) until[0, 3] (y > 0)", "(x > 0) until[2, 5] (y > 0)", "(x > 0) until[4, 4] (y > 0)",
    "(x > 0) since[0, 3] (y > 0)", "(x > 0) since[2, 5] (y > 0)", "(x > 0) since[3, inf] (y > 0)",
    "always[2, 9] (x > 0)", "eventually[0, 7] (x > 0)", "historically[1, 6] (x > 0)", "once[3, inf] (x > 0)",
    "always[0, 10] ((x > 0) implies eventually[0, 5] (y < 1))",
    "((x > 0) until[1, 4] (y > 0)) and once[2, 3] (x > y) or not (eventually[3, 3] (z > 0) iff (x > 1))",
    "(eventually[0, 2] (x > 0)) until[1, 3] (historically[0, 4] (y > 0))",
])
@pytest.mark.parametrize("realtime", [False, True])
def test_fixed_formulas_on_long_traces(text, realtime):
    # Long traces: many blocks of the until scheme, wedges that fill and drain, both ends clipped.
    rng = np.random.default_rng(abs(hash(text)) % 2 ** 32)
    doc = doc_of(text)
    for n in (1, 2, 3, 4, 5, 6, 7, 11, 12, 13, 50, 301):
        trace = {s: rng.integers(-3, 4, size=n).astype(float) for s in SIGNALS}  # many ties
        offline = doc.robustness("phi", trace, 1.0, check_horizon=False)
        assert_same(stream_signal(doc, "phi", trace, 1.0, check_horizon=False, realtime=realtime), offline,
                    context=f"{text} n={n}")


def test_shared_subformula_with_two_delays():
    # One sub-formula read by parents of different latencies: one node, two delay lines.
    text = "(x > 0 and eventually[0, 3] (y > 0)) or (x > 0 and always[0, 7] (z > 0)) or (x > 0)"
    doc = doc_of(text)
    rng = np.random.default_rng(3)
    trace = {s: rng.standard_normal(40) for s in SIGNALS}
    assert_same(stream_signal(doc, "phi", trace, 1.0, check_horizon=False),
                doc.robustness("phi", trace, 1.0, check_horizon=False))


def test_terms_match_numpy_bit_for_bit():
    doc = stlc.loads("signal x, y\nparam c = 3\n"
                     "spec phi = (x / y + abs(x) ^ 3 - sqrt(abs(y)) * min(x, y, c) / max(x, 2)) ^ 2 > (-x) ^ -1\n")
    rng = np.random.default_rng(0)
    trace = {"x": rng.standard_normal(200), "y": rng.standard_normal(200)}
    offline = doc.robustness("phi", trace, 1.0)
    assert np.array_equal(stream_signal(doc, "phi", trace, 1.0), offline)


@pytest.mark.parametrize("spec", ["x / y > 0", "x * y ^ -1 > 0"])
def test_division_by_zero_is_the_same_error_as_offline(spec):
    doc = stlc.loads(f"signal x, y\nspec phi = {spec}\n")
    trace = {"x": [1.0, -1.0, 2.0, 3.0], "y": [1.0, 2.0, -0.0, 0.0]}
    errors = []
    for evaluate in (stream_signal, lambda *a: doc.robustness(*a[1:])):
        with pytest.raises(TraceError) as err:
            evaluate(doc, "phi", trace, 1.0)
        errors.append(str(err.value))
    assert errors[0] == errors[1]
    assert "E402" in errors[0] and "division by zero at t = 2 s (sample 2)" in errors[0]


# --------------------------------------------------------------------------- latency, by hand

def test_latency_by_hand():
    doc = stlc.loads("signal x\nspec fut = always[0, 1] (x > 0)\nspec past = historically[0, 1] (x > 0)\n"
                     "spec mix = eventually[0.5, 0.5] (once[0, 1] (x > 0))\n")
    xs = [3.0, 2.0, 5.0, -1.0]
    fut, past, mix = doc.online("fut", 0.5), doc.online("past", 0.5), doc.online("mix", 0.5)
    assert (fut.latency, past.latency, mix.latency) == (2, 0, 1)
    assert fut.latency_s == 1.0
    out_f, out_p, out_m = [], [], []
    for j, x in enumerate(xs):
        out_f.append(fut.update(10 + 0.5 * j, {"x": x}))
        out_p.append(past.update(10 + 0.5 * j, {"x": x}))
        out_m.append(mix.update(10 + 0.5 * j, {"x": x}))
    # future window [k, k+2 samples]: the value of sample k arrives with sample k + 2, stamped t_k
    assert out_f == [[], [], [(10.0, 2.0)], [(10.5, -1.0)]]
    assert fut.finish() == [(11.0, -1.0), (11.5, -1.0)]
    # past: final at once
    assert out_p == [[(10.0, 3.0)], [(10.5, 2.0)], [(11.0, 2.0)], [(11.5, -1.0)]]
    assert past.finish() == []
    # once over [k-2, k] at k+1: max(x[k-1..k+1])
    assert out_m == [[], [(10.0, 3.0)], [(10.5, 5.0)], [(11.0, 5.0)]]
    assert mix.finish() == [(11.5, -math.inf)]  # the window [k+1, k+1] is past the end


def test_step_is_update_without_time():
    doc = doc_of("always[0, 3] ((x > 0) implies eventually[0, 2] (y < 1))")
    rng = np.random.default_rng(1)
    trace = {s: rng.standard_normal(30) for s in SIGNALS}
    a, b = doc.online("phi", 1.0), doc.online("phi", 1.0)
    for j in range(30):
        row = {s: float(trace[s][j]) for s in SIGNALS}
        got = a.update(None, row)
        v = b.step(row)
        assert (got == [] and v is None) or got[0][1] == v
    assert a.finish() == b.finish()
    assert a.samples == 30


def test_numpy_scalars_and_ints_are_accepted():
    doc = doc_of("eventually[0, 1] (x + y > z)")
    mon = doc.online("phi", 1.0)
    mon.update(0, {"x": np.float64(1.0), "y": 2, "z": np.float32(0.5)})
    (t, v), = mon.update(1, {"x": 0.0, "y": 0.0, "z": 0.0})
    assert (t, v) == (0.0, 2.5)


# --------------------------------------------------------------------------- rejection: E601, E603

def test_unbounded_future_is_rejected_with_its_location():
    src = ("signal x, y\n"
           "spec a = always (x > 0)\n"
           "spec b = historically (x > 0) and eventually[0, 1] (y > 0)\n"
           "spec c = (x > 0) until (y > 0)\n"
           "spec d = once (eventually (x > 0))\n")
    doc = stlc.loads(src, "specs/online_test.stl")
    with pytest.raises(stlc.SpecError) as exc:
        doc.online("a", 0.1)
    d, = exc.value.diagnostics
    assert d.code == "E601"
    assert (d.span.line, d.span.column) == (2, 10)
    assert "whole future" in d.message and "'always'" in d.message
    assert "historically" in d.help and "always[0, 5]" in d.help and "offline" in d.help
    rendered = exc.value.render()
    assert rendered.startswith("specs/online_test.stl:2:10: error[E601]")
    assert "^~~~" in rendered
    doc.online("b", 0.1)  # unbounded past is fine
    with pytest.raises(stlc.SpecError) as exc:
        doc.online("c", 0.1)
    assert exc.value.codes == ["E601"] and "'since'" in exc.value.diagnostics[0].help
    assert (exc.value.diagnostics[0].span.line, exc.value.diagnostics[0].span.column) == (4, 10)
    with pytest.raises(stlc.SpecError) as exc:
        doc.online("d", 0.1)
    assert exc.value.codes == ["E601"] and exc.value.diagnostics[0].span.column == 16


def test_every_unbounded_operator_is_reported_at_once():
    doc = stlc.loads("signal x\nspec s = always (x > 0) and eventually (x > 1) and (x > 0 until x > 2)\n")
    with pytest.raises(stlc.SpecError) as exc:
        doc.online("s", 1.0)
    assert exc.value.codes == ["E601", "E601", "E601"]


def test_the_loco_spec_is_rejected_where_it_is_unbounded():
    path = os.path.join(ROOT, "specs", "loco", "loco.stl")
    if not os.path.exists(path):
        pytest.skip("specs/loco/loco.stl not there")
    doc = stlc.load(path)
    with pytest.raises(stlc.SpecError) as exc:
        doc.online("phi_loco", 0.01)
    assert set(exc.value.codes) == {"E601"}
    assert all(d.span.file.endswith(".stl") and d.span.line > 0 for d in exc.value.diagnostics)


def test_logsumexp_until_is_rejected():
    doc = doc_of("(x > 0) until[0, 2] (y > 0)")
    with pytest.raises(stlc.SpecError) as exc:
        doc.online("phi", 1.0, semantics=stlc.LogSumExp(2.0))
    assert exc.value.codes == ["E603"]
    assert "since" in exc.value.diagnostics[0].help


# --------------------------------------------------------------------------- time stamps: E602

@pytest.mark.parametrize("times,bad", [
    ([0.0, 0.1, 0.3], 2),          # a gap: one sample missing
    ([0.0, 0.1, 0.1], 2),          # repeated
    ([0.0, 0.1, 0.05], 2),         # backwards
    ([0.0, 0.15], 1),              # wrong period
])
def test_time_must_advance_by_dt(times, bad):
    mon = doc_of("eventually[0, 0.2] (x > 0)").online("phi", 0.1)
    for j, t in enumerate(times):
        if j == bad:
            with pytest.raises(stlc.TraceError) as exc:
                mon.update(t, {"x": 1.0, "y": 0.0, "z": 0.0})
            d, = exc.value.diagnostics
            assert d.code == "E602" and f"sample {bad}" in d.message and "dt = 0.1 s" in d.message
            return
        mon.update(t, {"x": 1.0, "y": 0.0, "z": 0.0})


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_time_stamp_is_e602(bad):
    mon = doc_of("eventually[0, 0.2] (x > 0)").online("phi", 0.1)
    for j in (0, 1):   # the first stamp (no t_0 yet) and a later one
        with pytest.raises(stlc.TraceError) as exc:
            mon.update(bad, {"x": 1.0})
        assert exc.value.codes == ["E602"] and f"sample {j}" in exc.value.diagnostics[0].message
        mon.update(0.1 * j, {"x": 1.0})
    assert mon.samples == 2 and mon.time_of(1) == 0.1


def test_a_failed_first_sample_leaves_no_time_origin():
    # The first stamp sets t_0 = t - j dt; if that sample then fails (E410), nothing is consumed, so a
    # different first stamp is accepted and sets t_0 itself (by hand: 7.0, not 3.0).
    mon = doc_of("x > 0").online("phi", 0.5)
    with pytest.raises(stlc.TraceError):
        mon.update(3.0, {"y": 1.0})
    assert mon.update(7.0, {"x": 2.0}) == [(7.0, 2.0)]
    assert mon.update(7.5, {"x": 1.0}) == [(7.5, 1.0)]
    with pytest.raises(stlc.TraceError) as exc:
        mon.update(8.5, {"x": 1.0})    # a gap after the origin 7.0
    assert exc.value.codes == ["E602"] and "comes 1 s after" in exc.value.diagnostics[0].message
    # samples without stamps first: the first stamp, at sample 2, puts t_0 two periods before it
    mon = doc_of("x > 0").online("phi", 0.5)
    mon.update(None, {"x": 1.0}), mon.update(None, {"x": 1.0})
    assert mon.update(3.0, {"x": 4.0}) == [(3.0, 4.0)] and mon.time_of(0) == 2.0


def test_time_stamps_from_a_simulator_clock_are_accepted():
    # A clock that accumulates dt in floating point (2 kHz for 100 s) drifts by far less than the tolerance.
    mon = doc_of("historically[0, 0.01] (x > 0)").online("phi", 0.0005)
    t = 0.0
    for _ in range(200000):
        mon.update(t, {"x": 1.0})
        t += 0.0005
    assert mon.samples == 200000


# --------------------------------------------------------------------------- trace errors

def test_trace_errors_reuse_the_offline_codes():
    doc = stlc.loads("signal x, y\nspec phi = eventually[0, 1] (sqrt(x) > y)\n")
    mon = doc.online("phi", 1.0)
    with pytest.raises(stlc.TraceError) as exc:
        mon.update(0.0, {"x": 1.0})
    assert exc.value.codes == ["E410"] and "'y'" in exc.value.diagnostics[0].message
    with pytest.raises(stlc.TraceError) as exc:
        mon.update(0.0, {"x": math.nan, "y": 1.0})
    assert exc.value.codes == ["E412"]
    with pytest.raises(stlc.TraceError) as exc:
        mon.update(0.0, {"x": "a", "y": 1.0})
    assert exc.value.codes == ["E411"]
    with pytest.raises(stlc.TraceError) as exc:
        mon.update(0.0, {"x": -1.0, "y": 1.0})
    d, = exc.value.diagnostics
    assert d.code == "E402" and d.span.line == 2  # the sqrt, as the offline monitor says
    with pytest.raises(stlc.TraceError) as offline:
        doc.robustness("phi", {"x": [-1.0, 1.0], "y": [1.0, 1.0]}, 1.0)
    assert offline.value.diagnostics[0].span == d.span


def test_overflowing_but_finite_inputs_are_not_an_error():
    doc = stlc.loads("signal x, y\nspec phi = x > y\n")
    mon = doc.online("phi", 1.0)
    assert mon.update(0.0, {"x": 1e308, "y": 1e308}) == [(0.0, 0.0)]


def test_no_update_after_finish():
    mon = doc_of("x > 0").online("phi", 1.0)
    mon.update(0.0, {"x": 1.0})
    mon.finish()
    assert mon.finish() == []
    with pytest.raises(stlc.TraceError) as exc:
        mon.update(1.0, {"x": 1.0})
    assert exc.value.codes == ["E605"]


def test_stream_signal_validates_like_the_offline_check():
    doc = doc_of("always[0, 5] (x > 0)")
    with pytest.raises(stlc.TraceError) as exc:
        stream_signal(doc, "phi", {"x": [1.0, 2.0]}, 1.0)
    assert exc.value.codes == ["E403"]


def test_spec_without_signals():
    doc = stlc.loads("signal x\nspec q = true\nspec r = always[0, 1] false\nspec s = once[1, 2] true\n")
    for name in ("q", "r", "s"):
        assert_same(stream_signal(doc, name, {"x": [1.0, 2.0, 3.0]}, 1.0, check_horizon=False),
                    doc.robustness(name, {"x": [1.0, 2.0, 3.0]}, 1.0, check_horizon=False))


def test_param_override_in_terms():
    doc = stlc.loads("signal x\nparam c = 1\nspec phi = eventually[0, 1] (x > c)\n")
    mon = OnlineMonitor(doc, "phi", 1.0, params={"c": 2.0})
    mon.update(0, {"x": 3.0})
    assert mon.update(1, {"x": 0.0}) == [(0.0, 1.0)]


# --------------------------------------------------------------------------- memory

@pytest.mark.parametrize("text,window", [
    ("always[0, 50] (x > 0)", 51), ("eventually[10, 60] (x > 0)", 51), ("historically[0, 40] (x > 0)", 41),
    ("once[5, 30] (x > 0)", 26), ("(x > 0) until[0, 30] (y > 0)", 31), ("(x > 0) since[0, 30] (y > 0)", 31),
    ("(x > 0) until[5, 30] (y > 0)", 26), ("(x > 0) since[5, 30] (y > 0)", 26), ("historically (x > 0)", 1),
])
@pytest.mark.parametrize("realtime", [False, True])
def test_memory_per_node_is_bounded_by_the_window(text, window, realtime):
    doc = doc_of(text)
    mon = doc.online("phi", 1.0, realtime=realtime)
    rng = np.random.default_rng(0)
    # a decreasing run then noise: the worst case for a min wedge is a monotone stretch
    xs = np.concatenate([np.linspace(10, -10, 3000), rng.standard_normal(7000)])
    ys = rng.standard_normal(10000)
    biggest = 0
    for j in range(10000):
        mon.update(None, {"x": float(xs[j]), "y": float(ys[j]), "z": 0.0})
        if j % 97 == 0 or j > 9990:
            for what, sizes, bound in mon.buffer_sizes():
                assert max(sizes) <= bound, (what, sizes, bound)
                biggest = max(biggest, max(sizes))
    # no buffer holds more than one window (plus one: the wedge before its front expires), a delay line
    # at most its delay
    assert biggest <= window + 1
    for what, sizes, bound in mon.buffer_sizes():
        if not what.startswith("delay line"):
            assert bound <= window + 1, (what, bound)


# --------------------------------------------------------------------------- early stop (the simulator)

def test_violation_watch_on_an_unbounded_always():
    doc = stlc.loads("signal x, y\nspec s = always (x > 0) and eventually (y > 0)\n")
    watch = early_stop(doc, "s", dt=0.1)
    assert len(watch.skipped) == 1 and watch.skipped[0].startswith("eventually")
    verdicts = [watch.update(0.1 * i, {"x": v, "y": 0.0}) for i, v in enumerate([1.0, 0.5, -0.2, 3.0])]
    assert verdicts == [False, False, True, True]
    assert watch.bound == -0.2 and "t = 0.2 s" in watch.reason


def test_violation_watch_bound_is_the_offline_robustness_at_the_end():
    doc = stlc.loads("signal x, y\nspec s = always[0, 2] (eventually[0, 0.5] (x > 0)) and (y > 0 since[0, 1] x > 1)\n")
    rng = np.random.default_rng(5)
    trace = {"x": rng.standard_normal(60), "y": rng.standard_normal(60)}
    watch = ViolationWatch(doc, "s", 0.1)
    first = None
    for j in range(60):
        if watch.update(0.1 * j, {"x": float(trace["x"][j]), "y": float(trace["y"][j])}) and first is None:
            first = j
    watch.finish()
    rho0 = float(doc.robustness("s", trace, 0.1)[0])
    assert watch.bound == rho0
    assert watch.violated == (rho0 < 0)
    if rho0 < 0:
        assert first is not None and first < 60 and watch.reason


# --------------------------------------------------------------------------- the CLI

def _check(*args):
    proc = subprocess.run([sys.executable, "-m", "stlc", "check", *args], cwd=ROOT, capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def test_cli_online_json_equals_offline():
    spec, trace = "specs/reach_avoid.stl", "examples/reach_avoid.csv"
    rc_off, out_off, _ = _check(spec, trace, "--json", "--signal")
    rc_on, out_on, err = _check(spec, trace, "--json", "--signal", "--online")
    assert rc_on == rc_off == 0, err
    off, on = json.loads(out_off), json.loads(out_on)
    assert on["backend"] == "online"
    for key in ("spec_file", "trace", "dt", "samples", "semantics"):
        assert on[key] == off[key]
    assert len(on["results"]) == len(off["results"])
    for a, b in zip(off["results"], on["results"]):
        assert (a["spec"], a["robustness"], a["satisfied"]) == (b["spec"], b["robustness"], b["satisfied"])
        assert a["signal"] == b["signal"]


def test_cli_online_exit_codes(tmp_path):
    (tmp_path / "s.stl").write_text("signal x\nspec ok = historically (x > -5)\nspec bad = eventually[0, 0.2] (x > 3)\n"
                                    "spec unbounded = always (x > 0)\n")
    (tmp_path / "t.csv").write_text("time,x\n0,1\n0.1,2\n0.2,0.5\n0.3,1\n")
    spec, trace = str(tmp_path / "s.stl"), str(tmp_path / "t.csv")
    assert _check(spec, trace, "--spec", "ok", "--online")[0] == 0
    rc, out, _ = _check(spec, trace, "--spec", "bad", "--online")
    assert rc == 1 and "VIOLATED" in out
    rc, _, err = _check(spec, trace, "--spec", "unbounded", "--online")
    assert rc == 2 and "error[E601]" in err and "s.stl:4:18" in err and "Traceback" not in err
    for name in ("ok", "bad"):
        rc_off, out_off, _ = _check(spec, trace, "--spec", name, "--json", "--signal")
        rc_on, out_on, _ = _check(spec, trace, "--spec", name, "--json", "--signal", "--online")
        assert rc_on == rc_off
        assert json.loads(out_on)["results"][0]["signal"] == json.loads(out_off)["results"][0]["signal"]


def test_externs_use_the_numpy_implementation_on_floats():
    doc = stlc.loads("signal x\nextern def gain(a)\nspec phi = eventually[0, 1] (gain(x) > 1)\n")
    doc.register("gain", lambda a: np.abs(a) * 2.0)
    trace = {"x": [0.1, -2.0, 0.3, 0.4]}
    assert_same(stream_signal(doc, "phi", trace, 1.0), doc.robustness("phi", trace, 1.0))
    bare = stlc.loads("signal x\nextern def gain(a)\nspec phi = gain(x) > 1\n")
    with pytest.raises(stlc.SpecError) as exc:
        bare.online("phi", 1.0)
    assert exc.value.codes == ["E232"]


def test_violation_watch_on_the_loco_spec():
    path = os.path.join(ROOT, "specs", "loco", "loco.stl")
    if not os.path.exists(path):
        pytest.skip("specs/loco/loco.stl not there")
    doc = stlc.load(path)
    watch = early_stop(doc, "phi_loco", dt=0.01)
    assert watch.skipped, "the unbounded eventually is skipped: it can only fail at the end"
    signals = {s: 0.0 for s in doc.signals}
    for j in range(50):
        signals["foot_x"] = 0.01 * j if j < 40 else -100.0   # leaves the treadmill at sample 40
        if watch.update(0.01 * j, signals):
            break
    assert j == 40 and watch.violated and "t = 0.4 s" in watch.reason


def test_finish_without_samples_and_twice():
    mon = doc_of("(x > 0) until[1, 3] (y > 0) and eventually[0, 2] (z > 0)").online("phi", 1.0)
    assert mon.finish() == [] and mon.finish() == []


def test_a_failed_update_leaves_the_monitor_unchanged():
    doc = doc_of("eventually[0, 2] (x > y)")
    mon, ref = doc.online("phi", 0.5), doc.online("phi", 0.5)
    for j, (x, y) in enumerate([(1.0, 0.0), (2.0, 1.0), (0.0, 3.0), (4.0, 0.5)]):
        with pytest.raises(stlc.TraceError):
            mon.update(0.5 * j, {"x": x})              # y missing: E410, nothing consumed
        assert mon.update(0.5 * j, {"x": x, "y": y}) == ref.update(0.5 * j, {"x": x, "y": y})
    assert mon.finish() == ref.finish()


def test_realtime_bounds_the_work_of_every_update():
    # A window of 1000 samples over a monotone run then a drop (the wedge's worst case: ~1000 pops in
    # one update) and an until (a 1000-step block pass): the realtime monitor calls its operation a
    # bounded number of times per update whatever the data.
    from stlc.online import realtime as rt

    calls = [0]

    def counted_min(x, y):
        calls[0] += 1
        return x if x < y else y

    push, _, _, _ = rt.sliding(1000, counted_min, math.inf)
    worst = 0
    for i in range(5000):
        calls[0] = 0
        push(float(i % 2500) if i < 4000 else -float(i))
        worst = max(worst, calls[0])
    assert worst <= 6
    doc = doc_of("(x > 0) until[0, 999] (y > 0) and always[0, 999] (x > -1)")
    rng = np.random.default_rng(0)
    trace = {"x": np.concatenate([np.linspace(0, 5, 2500), rng.standard_normal(1500)]),
             "y": rng.standard_normal(4000), "z": np.zeros(4000)}
    assert_same(stream_signal(doc, "phi", trace, 1.0, realtime=True), doc.robustness("phi", trace, 1.0))
