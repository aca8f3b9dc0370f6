"""update_many (blocks of samples) and interval robustness of pending samples (RoSI, eager verdicts).

update_many must return exactly what update returns sample by sample, on random formulas, traces and
block splits, errors included. Every pending interval must contain the final offline value (the numpy
reference monitor on the whole trace, a second implementation), for every length the trace may end at;
an eager verdict never disagrees with the final value and comes before the value is final.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from naive_monitor import SIGNALS, strategies, to_stlc
from test_online import doc_of, online_form

import stlc
from stlc.diagnostics import TraceError

_terms, _formulas, _traces = strategies()


def by_updates(mon, trace, times):
    out = []
    for j, t in enumerate(times):
        out += mon.update(t, {s: float(trace[s][j]) for s in mon.signals})
    return out


def by_blocks(mon, trace, times, cuts):
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        out += mon.update_many(times[a:b],
                               {s: np.asarray(trace[s][a:b]) for s in mon.signals})
    return out


# --------------------------------------------------------------------------- update_many

@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(max_leaves=6), _traces(1, 40), st.data(), st.booleans())
def test_update_many_equals_update_one_by_one(formula, trace, data, stamped):
    doc = doc_of(to_stlc(online_form(formula), 1.0))
    n = len(trace["x"])
    times = [0.5 + j for j in range(n)] if stamped else [None] * n
    cuts = sorted(set([0, n] + data.draw(st.lists(st.integers(0, n), max_size=6))))
    one = doc.online("phi", 1.0)
    many = doc.online("phi", 1.0)
    expected = by_updates(one, trace, times) + one.finish()
    got = by_blocks(many, trace, times, cuts) + many.finish()
    assert got == expected
    offline = doc.robustness("phi", trace, 1.0, check_horizon=False)
    np.testing.assert_allclose([v for _, v in got], offline, rtol=0, atol=1e-12)


@pytest.mark.parametrize("text", [
    "always[2, 9] (x > 0)", "eventually[0, 7] (x > 0)", "historically[1, 6] (x > 0)",
    "always[0, 10] ((x > 0) implies eventually[0, 5] (y < 1))", "always[0, 0] (x > 0) or once[0, 0] (y > x)",
    "(x > 0 and eventually[0, 3] (y > 0)) or (x > 0 and always[0, 7] (z > 0)) or (x > 0)",
    "not (eventually[3, 3] (z > 0) iff (x > 1)) and historically[2, 5] (abs(x) ^ 2 > y * 3)",
    "always[0, 20] (x < 0.5) or always[20, 30] (x > 0)", "true and (x > 0)",
])
def test_numpy_blocks_leave_the_state_of_as_many_updates(text):
    # Windows, delays and connectives only: update_many computes the block with numpy
    # (stlc.online.blocks); mixed with single updates and finish, every value is update's.
    rng = np.random.default_rng(5)
    doc = doc_of(text)
    for n in (1, 3, 17, 64, 400):
        trace = {s: rng.integers(-3, 4, size=n).astype(float) for s in SIGNALS}   # many ties
        one = doc.online("phi", 1.0)
        expected = by_updates(one, trace, [float(j) for j in range(n)]) + one.finish()
        many = doc.online("phi", 1.0)
        assert many._kernel is not None, text
        many._kernel.min_block = 1   # every block through numpy, however short
        cuts = sorted(set([0, n, *rng.integers(0, n + 1, size=5).tolist()]))
        got = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            part = {s: trace[s][a:b] for s in SIGNALS}
            if rng.random() < 0.3:
                got += by_updates(many, part, [float(j) for j in range(a, b)])
            else:
                got += many.update_many(np.arange(a, b, dtype=float), part)
        assert got + many.finish() == expected, (text, n)


def test_update_many_stops_at_the_same_bad_sample_as_update():
    doc = stlc.loads("signal x\nspec s = always[0, 2] (x > 0)\n")
    xs = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    for times, values, code in [([0, 1, 2, 3, 4.5, 5], xs, "E602"),              # a time off the grid
                                ([0, 1, 2, 3, 4, 5], xs[:3] + [float("nan")] + xs[4:], "E412"),
                                ([0, 1, 2, 3, 4, 5], xs[:4] + ["a"] + xs[5:], "E411")]:
        one, many = doc.online("s", 1.0), doc.online("s", 1.0)
        got_one = []
        with pytest.raises(TraceError) as err_one:
            for t, v in zip(times, values):
                got_one += one.update(t, {"x": v})
        with pytest.raises(TraceError) as err_many:
            many.update_many(times, {"x": values})
        assert code in err_many.value.codes and str(err_many.value) == str(err_one.value)
        assert err_many.value.partial == got_one and many.samples == one.samples
        assert many.finish() == one.finish()


def test_update_many_rejects_columns_of_different_lengths():
    doc = stlc.loads("signal x, y\nspec s = (x > 0) and (y > 0)\n")
    mon = doc.online("s", 1.0)
    with pytest.raises(TraceError) as err:
        mon.update_many([0.0, 1.0], {"x": [1.0, 2.0], "y": [1.0]})
    assert "E413" in err.value.codes and mon.samples == 0


# --------------------------------------------------------------------------- intervals, by hand

def test_pending_intervals_by_hand():
    # always[0, 3] (x > 0) after x = 3, 1: both values can still drop to -inf (unseen samples), and
    # can be at most the least seen value of their window; the sign is open.
    doc = stlc.loads("signal x\nspec s = always[0, 3] (x > 0)\n")
    mon = doc.online("s", 1.0, intervals=True)
    mon.update(0.0, {"x": 3.0})
    mon.update(1.0, {"x": 1.0})
    assert mon.pending() == [(0.0, -np.inf, 1.0), (1.0, -np.inf, 1.0)]
    assert mon.verdicts() == []
    mon.update(2.0, {"x": -2.0})          # every window holding sample 2 is violated now
    assert mon.verdicts() == [(0.0, False, -np.inf, -2.0), (1.0, False, -np.inf, -2.0),
                              (2.0, False, -np.inf, -2.0)]
    assert mon.verdicts() == []           # each sample once


def test_eventually_is_satisfied_at_once():
    doc = stlc.loads("signal x\nspec s = eventually[0, 5] (x > 1)\n")
    mon = doc.online("s", 1.0, intervals=True)
    mon.update(0.0, {"x": 4.0})
    assert mon.pending() == [(0.0, 3.0, np.inf)]
    assert mon.verdicts() == [(0.0, True, 3.0, np.inf)]


def test_iff_interval_by_hand():
    # (eventually[0, 2] x > 0) iff (y > 0): the left side is in [x0, inf) = [1, inf), the right is 5;
    # -|a - 5| is at most 0 (a may be 5) and unbounded below.
    doc = stlc.loads("signal x, y\nspec s = (eventually[0, 2] (x > 0)) iff (y > 0)\n")
    mon = doc.online("s", 1.0, intervals=True)
    mon.update(0.0, {"x": 1.0, "y": 5.0})
    assert mon.pending() == [(0.0, -np.inf, 0.0)]
    mon.update(1.0, {"x": 7.0, "y": 0.0})   # sample 0: a in [7, inf), b = 5: -|a - b| <= -2
    assert mon.pending()[0] == (0.0, -np.inf, -2.0)


def test_intervals_need_the_standard_semantics():
    doc = stlc.loads("signal x\nspec s = always[0, 3] (x > 0)\n")
    with pytest.raises(stlc.SpecError) as err:
        doc.online("s", 1.0, semantics=stlc.LogSumExp(2.0), intervals=True)
    assert "E603" in err.value.codes
    with pytest.raises(ValueError):
        doc.online("s", 1.0).pending()


# --------------------------------------------------------------------------- intervals, random

@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(max_leaves=6), _traces(2, 30), st.data())
def test_intervals_contain_the_final_value_for_every_continuation(formula, trace, data):
    text = to_stlc(online_form(formula), 1.0)
    doc = doc_of(text)
    n = len(trace["x"])
    mon = doc.online("phi", 1.0, intervals=True)
    lat = mon.latency
    # the trace as a whole, and the same trace ending early: the value of sample k must lie in the
    # interval computed after sample j for every end n' >= j
    ends = sorted(set([n] + data.draw(st.lists(st.integers(1, n), max_size=3))))
    final = {m: doc.robustness("phi", {s: v[:m] for s, v in trace.items()}, 1.0, check_horizon=False)
             for m in ends}
    decided = {}
    for j in range(n):
        mon.update(float(j), {s: float(trace[s][j]) for s in SIGNALS})
        pending = mon.pending()
        assert [round(t) for t, _, _ in pending] == list(range(max(0, j + 1 - lat), j + 1))
        for t, lo, hi in pending:
            k = round(t)
            assert lo <= hi
            for m in ends:
                if m > j:   # a trace of m samples has seen this one
                    assert lo <= final[m][k] <= hi, (text, j, k, m, lo, hi, final[m][k])
        for t, satisfied, _lo, _hi in mon.verdicts():
            k = round(t)
            assert k not in decided and j < k + lat   # before the value is final
            decided[k] = satisfied
    for k, satisfied in decided.items():
        assert (final[n][k] > 0) == satisfied and final[n][k] != 0, (text, k)


def test_intervals_with_an_unbounded_past_above_a_delay():
    # historically (eventually[0, 3] x > 0): history unbounded above a delayed node, so the record is
    # capped; the intervals stay sound (and the value of samples long past final is exact).
    doc = stlc.loads("signal x\nspec s = historically (eventually[0, 3] (x > 0))\n")
    rng = np.random.default_rng(1)
    xs = rng.standard_normal(400) + 1.5
    final = doc.robustness("s", {"x": xs}, 1.0, check_horizon=False)
    mon = doc.online("s", 1.0, intervals=True)
    for j, x in enumerate(xs):
        mon.update(float(j), {"x": float(x)})
        for t, lo, hi in mon.pending():
            assert lo <= final[round(t)] <= hi
