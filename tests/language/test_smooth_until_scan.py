"""The numpy monitor's smooth (LogSumExp) until/since: the Moebius-map scan of stlc.smooth_until equals
the sequential recurrence (NumpyOps.recurrence), including infinite operands, and small cases by hand."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stlc
from stlc.monitor import NumpyOps
from stlc.semantics import LogSumExp
from stlc.smooth_until import BLOCK, smooth_until_scan

INF = math.inf
FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# finite values, true/false, and (through g = -inf at the end) windows past the trace's end
values = st.one_of(st.floats(-50, 50), st.sampled_from([INF, -INF, 0.0]))


def both(f, g, k, future):
    f, g = np.asarray(f, dtype=float), np.asarray(g, dtype=float)
    ops = NumpyOps(len(f))
    return ops.moebius_scan(f, g, LogSumExp(k), future), ops.recurrence(f, g, LogSumExp(k), future)


def assert_equal_to_rounding(scan, loop):
    assert np.array_equal(np.isposinf(scan), np.isposinf(loop)), (scan, loop)
    assert np.array_equal(np.isneginf(scan), np.isneginf(loop)), (scan, loop)
    np.testing.assert_allclose(scan, loop, rtol=1e-9, atol=1e-9)


@FAST
@given(st.integers(1, 3 * BLOCK + 5).flatmap(lambda n: st.tuples(
    st.lists(values, min_size=n, max_size=n), st.lists(values, min_size=n, max_size=n))),
       st.sampled_from([0.1, 1.0, 10.0, 100.0]), st.booleans(), st.integers(0, 6))
def test_scan_equals_the_recurrence(fg, k, future, empty_tail):
    f, g = (np.array(v) for v in fg)
    if empty_tail:  # an empty window at the end of the trace (the start, for since) gives g = -inf
        tail = slice(-empty_tail, None) if future else slice(None, empty_tail)
        g[tail] = -INF
    scan, loop = both(f, g, k, future)
    assert_equal_to_rounding(scan, loop)


@pytest.mark.parametrize("future", [True, False])
@pytest.mark.parametrize("k", [0.5, 10.0, 100.0])
@pytest.mark.parametrize("n", [1000, 4099])
def test_scan_equals_the_recurrence_on_long_traces(n, k, future):
    rng = np.random.default_rng(n + int(k))
    f, g = rng.normal(size=n) * 3 + 1, rng.normal(size=n) * 3
    f[rng.random(n) < 0.05], g[rng.random(n) < 0.05] = INF, -INF
    f[rng.random(n) < 0.02], g[rng.random(n) < 0.02] = -INF, INF
    f[100:300] = INF  # a long run of true
    scan, loop = both(f, g, k, future)
    assert_equal_to_rounding(scan, loop)


def test_scan_works_on_a_batch():
    rng = np.random.default_rng(7)
    f, g = rng.normal(size=(3, 50)), rng.normal(size=(3, 50))
    batch = smooth_until_scan(f, g, 2.0, True)
    rows = [NumpyOps(50).recurrence(f[i], g[i], LogSumExp(2.0), True) for i in range(3)]
    np.testing.assert_allclose(batch, np.stack(rows), rtol=1e-9, atol=1e-9)


LN15, LN16 = math.log(1.5), math.log(1.6)


@pytest.mark.parametrize("f,g,k,future,expected", [
    # one sample: U_0 = or(g_0, and(f_0, -inf)) = g_0
    ([3.0], [-2.0], 1.0, True, [-2.0]),
    # k = 1, f = g = 0: e^U = 1 + z / (z + 1) with z = e^U of the next sample: 1, 1.5, 1.6
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0, True, [LN16, LN15, 0.0]),
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0, False, [0.0, LN15, LN16]),
    # k = 2: the same in units of 1/k
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 2.0, True, [LN16 / 2, LN15 / 2, 0.0]),
    # f = true passes the next value on: or(-inf, and(inf, 2)) = 2
    ([INF, INF, INF], [-INF, -INF, 2.0], 1.0, True, [2.0, 2.0, 2.0]),
    # f = false cuts it: U_k = g_k
    ([-INF, -INF, -INF], [1.0, -1.0, 4.0], 3.0, True, [1.0, -1.0, 4.0]),
    # g = false everywhere (or only past the end): -inf; g = true now: +inf
    ([1.0, 2.0], [-INF, -INF], 1.0, True, [-INF, -INF]),
    ([1.0, 2.0], [INF, -INF], 1.0, True, [INF, -INF]),
    ([INF, 2.0], [-INF, INF], 1.0, True, [INF, INF]),
    # since looks back: g at sample 0 reaches sample 2 through f = true
    ([5.0, INF, INF], [2.0, -INF, -INF], 1.0, False, [2.0, 2.0, 2.0]),
])
def test_hand_computed_cases(f, g, k, future, expected):
    f, g = np.array(f), np.array(g)
    scan = NumpyOps(len(f)).moebius_scan(f, g, LogSumExp(k), future)
    assert_equal_to_rounding(scan, np.array(expected))
    assert_equal_to_rounding(NumpyOps(len(f)).recurrence(f, g, LogSumExp(k), future), np.array(expected))


def test_bounded_smooth_until_through_the_monitor():
    """Bounded smooth until/since through the monitor (the window product) equals the generic
    fallback (the recurrence cut after the window's length), on a long trace."""
    from stlc.lowering import ArrayOps

    doc = stlc.loads("signal x, y\nspec u = (x > -1) until[0.1, 0.5] (y > 1)\n"
                     "spec s = (x > -1) since[0, 0.3] (y > 1)\n")
    rng = np.random.default_rng(3)
    signals = {"x": rng.normal(size=2000), "y": rng.normal(size=2000)}
    sem = stlc.LogSumExp(5.0)
    fast = {name: doc.robustness(name, signals, 0.01, semantics=sem, check_horizon=False) for name in "us"}
    original = NumpyOps.moebius_window
    try:
        NumpyOps.moebius_window = ArrayOps.moebius_window
        slow = {name: doc.robustness(name, signals, 0.01, semantics=sem, check_horizon=False) for name in "us"}
    finally:
        NumpyOps.moebius_window = original
    for name in "us":
        assert_equal_to_rounding(fast[name], slow[name])


# ---------------------------------------------------------------------------- bounded: the window's maps


def truncated_recurrence(f, g, k, length, future):
    """``h_i o ... o h_{i+length-1}(-inf)`` one sample at a time: the definition of the bounded until."""
    sem, n = LogSumExp(k), len(f)
    ops = NumpyOps(1)
    step = 1 if future else -1
    out = np.empty(n)
    for i in range(n):
        window = [j for j in range(i, i + step * length, step) if 0 <= j < n]
        u = -INF
        for j in reversed(window):
            u = float(sem.disj2(ops, g[j], sem.conj2(ops, f[j], u)))
        out[i] = u
    return out


@FAST
@given(st.integers(1, 40).flatmap(lambda n: st.tuples(
    st.lists(values, min_size=n, max_size=n), st.lists(values, min_size=n, max_size=n))),
       st.sampled_from([0.5, 2.0, 20.0]), st.integers(1, 45), st.booleans())
def test_window_product_equals_the_truncated_recurrence(fg, k, length, future):
    f, g = (np.array(v) for v in fg)
    got = NumpyOps(len(f)).moebius_window(f, g, LogSumExp(k), length, future)
    assert_equal_to_rounding(got, truncated_recurrence(f, g, k, length, future))


def test_smooth_bounded_until_reads_nothing_past_its_horizon():
    # The regression: under LogSumExp(2), rho[0] of until[0, 1] moved by 0.031 when only sample 9
    # changed, because the window was conj'ed with the unbounded until over the whole trace.
    doc = stlc.loads("signal x, y\nspec u = (x > 0) until[0, 1] (y > 0)\n")
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=10), rng.normal(size=10)
    sem = LogSumExp(2.0)
    base = doc.robustness("u", {"x": x, "y": y}, 1.0, semantics=sem)
    assert doc.horizon("u", 1.0) == 1
    for j in range(2, 10):
        x2, y2 = x.copy(), y.copy()
        x2[j] += 5.0
        y2[j] -= 7.0
        assert doc.robustness("u", {"x": x2, "y": y2}, 1.0, semantics=sem)[0] == base[0]
    # by hand: disj(y0, conj(x0, y1)) with disj(a, b) = log(e^2a + e^2b) / 2
    conj = -np.logaddexp(-2 * x[0], -2 * y[1]) / 2
    assert base[0] == pytest.approx(np.logaddexp(2 * y[0], 2 * conj) / 2, rel=1e-12)
