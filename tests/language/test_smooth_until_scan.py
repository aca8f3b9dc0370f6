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
    return ops.until_scan(f, g, LogSumExp(k), future), ops.recurrence(f, g, LogSumExp(k), future)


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
    scan = NumpyOps(len(f)).until_scan(f, g, LogSumExp(k), future)
    assert_equal_to_rounding(scan, np.array(expected))
    assert_equal_to_rounding(NumpyOps(len(f)).recurrence(f, g, LogSumExp(k), future), np.array(expected))


def test_bounded_smooth_until_through_the_monitor():
    """Bounded smooth until/since (an unbounded scan plus windows) equals the same decomposition
    evaluated with the loop."""
    doc = stlc.loads("signal x, y\nspec u = (x > -1) until[0.1, 0.5] (y > 1)\n"
                     "spec s = (x > -1) since[0, 0.3] (y > 1)\n")
    rng = np.random.default_rng(3)
    signals = {"x": rng.normal(size=2000), "y": rng.normal(size=2000)}
    sem = stlc.LogSumExp(5.0)
    fast = {name: doc.robustness(name, signals, 0.01, semantics=sem, check_horizon=False) for name in "us"}
    original = NumpyOps.until_scan
    try:
        NumpyOps.until_scan = lambda self, f, g, semantics, future: self.recurrence(f, g, semantics, future)
        slow = {name: doc.robustness(name, signals, 0.01, semantics=sem, check_horizon=False) for name in "us"}
    finally:
        NumpyOps.until_scan = original
    for name in "us":
        assert_equal_to_rounding(fast[name], slow[name])
