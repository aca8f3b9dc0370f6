"""Pending intervals (RoSI) kept incrementally (stlc/online/pending.py) equal the on-demand definition.

``OnlineMonitor.pending()`` now reads :class:`stlc.online.pending.PendingIntervals`; it must return
exactly what :func:`stlc.online.intervals.pending_intervals` (the interval lowering of the whole record
per call, which ``pending()`` ran before) returns, after every sample and after blocks of samples,
asked for at irregular gaps (the leaf buffer converts only the new rows and wraps around), and its
intervals must hold the final offline value (the numpy evaluator on the whole trace)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from naive_monitor import SIGNALS, strategies, to_stlc
from test_online import doc_of, online_form

import stlc
from stlc.online.intervals import IntervalOps, pending_intervals
from stlc.online.pending import FastIntervalOps

_terms, _formulas, _traces = strategies()

# the issue's formulas (b: its body, as online); sampled at dt = 10 s, so that G[0, 1000] is 101 samples
ISSUE = {
    "f2": "always[0, 1000] ((x > 0.5) implies eventually[0, 100] (x < 0))",
    "f3": "(x < 0.5) until[0, 1000] (x < 0)",
    "f4": "always[0, 100] (x < 0.5) or always[100, 150] (x > 0)",
    "b": "(x > 0) implies eventually[0, 50] (y < 1)",
    "past": "historically (eventually[0, 30] (x > 0))",                          # the capped record
    "since": "(eventually[0, 40] (x > 0)) since[20, 300] (y > 0.3) and once[30, 90] (x < -0.5)",
    "hist": "historically[20, 60] (eventually[0, 30] (x > 0)) or once[0, 40] (always[10, 20] (y < 1))",
}


def reference(mon, t0=None):
    """pending() as it was: the interval lowering of the record, read at the pending samples."""
    out = pending_intervals(mon.formula, mon._leaves, mon._record, mon.samples, mon.latency)
    return out if t0 is None else [(mon.time_of(k), lo, hi) for k, lo, hi in out]


def chirp(n, dt, seed):
    """mstlo's chirp shape plus noise, and y five thousand seconds later (as bench/peers.py)."""
    t = np.arange(n) * dt
    rng = np.random.default_rng(seed)
    x = np.cos(2 * np.pi * (0.01 * t - 0.0001 * t ** 2 / 4)) + 0.1 * rng.standard_normal(n)
    return {"x": x, "y": np.roll(x, 500) + 0.5}


@pytest.mark.parametrize("name", ISSUE)
def test_issue_formulas_every_sample_equal_the_reference_and_hold_the_final_value(name):
    dt = 10.0
    doc = stlc.loads(f"signal x, y\nspec phi = {ISSUE[name]}\n")
    sig = chirp(320, dt, len(name))
    final = doc.robustness("phi", sig, dt, check_horizon=False)
    mon = doc.online("phi", dt, intervals=True)
    for j in range(320):
        mon.update(j * dt, {"x": float(sig["x"][j]), "y": float(sig["y"][j])})
        got = mon.pending()
        assert got == reference(mon, 0.0), (name, j)
        assert len(got) == min(j + 1, mon.latency)
        for t, lo, hi in got:
            assert lo <= final[round(t / dt)] <= hi, (name, j, t)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(max_leaves=6), _traces(2, 60), st.data())
def test_random_formulas_blocks_and_gaps_equal_the_reference(formula, trace, data):
    doc = doc_of(to_stlc(online_form(formula), 1.0))
    n = len(trace["x"])
    mon = doc.online("phi", 1.0, intervals=True)
    j = 0
    while j < n:
        # a block of 1 to 8 samples (update_many converts several rows at once), or one update
        size = data.draw(st.integers(1, 8))
        block = {s: np.asarray(trace[s][j:j + size], dtype=float) for s in SIGNALS}
        if size == 1:
            mon.update(float(j), {s: float(v[0]) for s, v in block.items()})
        else:
            mon.update_many(np.arange(j, j + len(block["x"]), dtype=float), block)
        j += size
        if data.draw(st.booleans()):   # asked for at irregular gaps
            assert mon._pending() == reference(mon)
            mon.verdicts()
    assert mon._pending() == reference(mon)


def test_the_leaf_buffer_wraps_and_rebuilds():
    # record of 5 samples (latency 4): after many samples the 10-column buffer has moved its last
    # columns to the front many times; a gap longer than the record converts the record anew
    doc = stlc.loads("signal x\nspec s = eventually[0, 4] (x > 0) and not always[1, 3] (x < 1)\n")
    rng = np.random.default_rng(3)
    xs = rng.standard_normal(200)
    mon = doc.online("s", 1.0, intervals=True)
    gaps = [1, 1, 2, 3, 0, 7, 1, 12, 1, 1, 4, 5, 6]
    i, j = 0, 0
    while j < len(xs):
        for _ in range(gaps[i % len(gaps)]):
            if j < len(xs):
                mon.update(float(j), {"x": float(xs[j])})
                j += 1
        i += 1
        assert mon._pending() == reference(mon)
    assert [b.shape for b in mon._rosi._buffers] == [(2, 10), (2, 10)]


def test_times_are_the_monitors_own_stamps():
    # t0 = 3.7, dt = 0.1: each time is t0 + k dt, the float time_of(k) gives
    doc = stlc.loads("signal x\nspec s = always[0, 2] (x > 0)\n")
    mon = doc.online("s", 0.1, intervals=True)
    for k in range(40):
        mon.update(3.7 + k * 0.1, {"x": float(np.sin(k))})
        got = mon.pending()
        assert [t for t, _, _ in got] == [mon.time_of(k) for k in range(max(0, k + 1 - mon.latency), k + 1)]
        assert got == reference(mon, 0.0)


def test_latency_zero_and_finished_have_nothing_pending():
    doc = stlc.loads("signal x\nspec f = (x < 0.5) and (x > -0.5)\nspec g = eventually[0, 2] (x > 0)\n")
    mon = doc.online("f", 1.0, intervals=True)
    mon.update(0.0, {"x": 0.1})
    assert mon.pending() == [] and mon.verdicts() == []
    mon = doc.online("g", 1.0, intervals=True)
    mon.update(0.0, {"x": -1.0})
    assert mon.pending() == [(0.0, -1.0, np.inf)]   # by hand: max(-1, unseen samples)
    mon.finish()
    assert mon.pending() == []


def intervals(rng, n):
    """Random intervals, with exact values, unknown bounds and infinities among them."""
    a, b = rng.standard_normal((2, n))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    lo[rng.random(n) < 0.15] = -np.inf
    hi[rng.random(n) < 0.15] = np.inf
    exact = rng.random(n) < 0.3
    hi[exact] = lo[exact] = np.where(np.isfinite(lo[exact]), lo[exact], 0.5)
    return np.stack([lo, hi])


@pytest.mark.parametrize("at_start", [True, False])
def test_fast_ops_equal_the_interval_ops(at_start):
    """Windows, until and since on FastIntervalOps give IntervalOps' values at every position (the
    positions near the record's ends included, which pending() reads only in part)."""
    rng = np.random.default_rng(11 + at_start)
    semantics = stlc.Standard()
    for n in (1, 2, 5, 9, 30):
        x, y = intervals(rng, n), intervals(rng, n)
        fast, ref = FastIntervalOps(n, at_start), IntervalOps(n, at_start)
        for (lo, hi), kind, future in [((lo, hi), kind, future) for lo, hi in
                                       [(0, 0), (0, 3), (1, 1), (2, 7), (4, 12), (0, 40), (3, None), (0, None)]
                                       for kind in ("min", "max") for future in (True, False)]:
            if future and hi is None:
                continue   # never online (E601)
            np.testing.assert_array_equal(fast.window_extremum(x, lo, hi, kind, future),
                                          ref.window_extremum(x, lo, hi, kind, future), err_msg=f"{n} {lo} {hi} {kind}")
            if hi is not None or not future:
                np.testing.assert_array_equal(semantics.until(fast, x, y, lo, hi, future),
                                              semantics.until(ref, x, y, lo, hi, future), err_msg=f"until {n} {lo} {hi}")
