"""The campaign's search (bisection, then the confirmation scan) on synthetic success functions:
pure Python, every expected number worked out by hand in the comments."""

import math

import pytest

from stlc.campaign.protocol import expected_trials, limit_search, run_search

STEP = 600.0 / 2 ** 7   # the bisection's resolution on [0, 600] with 7 steps: 4.6875 N


def _counting(success):
    calls = []

    def trial(f):
        calls.append(f)
        ok = success(f)
        return ok, "ok" if ok else f"failed at {f:g}"

    return trial, calls


@pytest.mark.parametrize("threshold", [250.0, 37.0, 512.3])
def test_a_monotone_threshold_is_confirmed_at_the_bisection_limit(threshold):
    trial, calls = _counting(lambda f: f < threshold)
    res = run_search(trial, 600.0, 7)
    lo = math.floor(threshold / STEP) * STEP       # the largest multiple of the step below the threshold
    assert res.bisection == pytest.approx(lo, abs=1e-3)
    assert res.confirmed == pytest.approx(lo, abs=1e-3)        # 0.95 lo and 0.9 lo lie below too
    assert res.first_failure == pytest.approx(lo + STEP, abs=1e-3)
    assert not res.capped and res.reason == f"failed at {res.first_failure:g}"
    assert len(calls) == len(set(calls)) == expected_trials(7, (0.05, 0.10)) == 10   # 600, 7 midpoints, 2 scans
    assert calls[-2:] == [round(res.bisection * 0.95, 3), round(res.bisection * 0.9, 3)]


def test_a_survived_top_is_capped_after_its_own_confirmation():
    trial, calls = _counting(lambda f: True)
    res = run_search(trial, 600.0, 7)
    assert res.capped and res.confirmed == 600.0 and math.isinf(res.first_failure)
    assert calls == [600.0, 570.0, 540.0]


def test_a_failure_below_the_bisection_limit_moves_the_confirmed_limit_down():
    # success below 400 N except in the hole [340, 360). Bisection: 600 F, 300 S, 450 F, 375 S, 412.5 F,
    # 393.75 S, 403.125 F, 398.4375 S -> 398.4375. Scan: 378.516 S, 358.594 F (in the hole). The first
    # failure is 358.594; the largest success below it is 300 (from the bisection); its scan 285, 270
    # recovers: confirmed 300.
    trial, calls = _counting(lambda f: f < 400.0 and not 340.0 <= f < 360.0)
    res = run_search(trial, 600.0, 7)
    assert res.bisection == pytest.approx(398.4375, abs=1e-3)
    assert res.first_failure == pytest.approx(358.594, abs=1e-3)
    assert res.confirmed == 300.0 and not res.capped
    assert calls[-4:] == [378.516, 358.594, 285.0, 270.0]
    assert res.simulations == 12


def test_no_success_at_all_gives_zero_and_the_smallest_failure():
    trial, calls = _counting(lambda f: False)
    res = run_search(trial, 600.0, 7)
    assert res.confirmed == 0.0 and res.bisection == 0.0
    assert res.first_failure == pytest.approx(STEP, abs=1e-3)
    assert len(calls) == 8   # 600 and the 7 midpoints: no candidate to confirm


def test_a_scan_with_no_success_below_the_failure_tries_ninety_percent_of_it():
    # success only in [145, 160): bisection 600 F, 300 F, 150 S, 225 F, 187.5 F, 168.75 F, 159.375 S,
    # 164.0625 F -> 159.375; scan 151.406 S, 143.438 F. No success is known below 143.438, so the next
    # candidate is 0.9 x 143.438 = 129.094 (F), then 0.9 of that, ... one trial per round, until the
    # candidate drops below half a step (2.34375 N): confirmed 0, and the first failure is the last
    # candidate tried, in [2.34375, 2.34375 / 0.9).
    trial, calls = _counting(lambda f: 145 <= f < 160)
    res = run_search(trial, 600.0, 7)
    assert res.bisection == pytest.approx(159.375, abs=1e-3)
    assert calls[8:11] == [151.406, 143.438, 129.094]
    assert res.confirmed == 0.0
    assert STEP / 2 - 1e-3 <= res.first_failure < STEP / 2 / 0.9
    n_rounds = math.ceil(math.log(143.438 / (STEP / 2)) / math.log(1 / 0.9))   # 143.438 x 0.9^k >= STEP / 2
    assert res.simulations == 10 + n_rounds - 1


def test_the_generator_is_driven_by_verdicts_and_never_asks_a_force_twice():
    gen = limit_search(100.0, 3)
    asked = [next(gen)]
    verdicts = {100.0: False, 50.0: True, 75.0: False, 62.5: True, 59.375: True, 56.25: True}
    try:
        while True:
            asked.append(gen.send((verdicts[asked[-1]], "")))
    except StopIteration as stop:
        res = stop.value
    assert asked == [100.0, 50.0, 75.0, 62.5, 59.375, 56.25]
    assert res.confirmed == 62.5 and res.first_failure == 75.0 and list(res.trials) == asked
