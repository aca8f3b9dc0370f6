"""One locomotion vocabulary for both simulators: the signal list read from specs/loco/signals.stl,
one push-limit search with one success criterion, one Push."""

import math

import numpy as np
import pytest

import stlc
from stlc.loco import limits
from stlc.loco.alip import AlipFootPlacement
from stlc.loco.limits import Recovery, judge_recovery, push_limit
from stlc.loco.push import Push
from stlc.loco.reduced_sim import evaluate_recovery, simulate
from stlc.loco.spec import SIGNALS_FILE, signal_names


def test_the_signal_list_is_the_one_of_signals_stl():
    declared = tuple(stlc.load(str(SIGNALS_FILE)).signals)
    assert signal_names() == declared and declared[0] == "com_x" and "keyframe" in declared
    import stlc.loco.reduced_sim as rs

    assert rs.SIGNALS == declared


def test_the_cassie_trace_columns_are_the_same_list():
    pytest.importorskip("stlc.sim.run")
    import stlc.sim.run as run
    import stlc.sim.trace as trace

    assert run.TRACE_SIGNALS == trace.TRACE_SIGNALS == signal_names()
    assert not set(trace.EXTRA_SIGNALS) & set(signal_names())


def test_the_reduced_trace_records_exactly_the_spec_signals(gait, verdict_doc):
    from stlc.loco.reduced_sim import POINT_MASS_SIGNALS, TRACE_EXTRA

    r = simulate(AlipFootPlacement(gait), gait, None, steps_after_push=1)
    assert tuple(r.trace.signals) == signal_names() + TRACE_EXTRA == ("com_x",) + signal_names()[1:] + ("swing_z",)
    # with the point mass' constants, every signal the verdict (recovery.stl) reads, and nothing else
    assert set(r.trace.signals) | set(POINT_MASS_SIGNALS) == set(verdict_doc.signals)


def _fake(threshold):
    calls = []

    def trial(f):
        calls.append(f)
        ok = f <= threshold
        return Recovery(ok, "recovered" if ok else f"fell at {f:g} N", 0.0, 0.0, [])

    return trial, calls


@pytest.mark.parametrize("threshold", [0.0, 37.0, 137.3, 599.9])
def test_push_limit_finds_a_known_threshold_to_the_bisection_tolerance(threshold):
    trial, calls = _fake(threshold)
    lim = push_limit(trial, 600.0, 7)
    assert calls[0] == 600.0 and lim.simulations == len(calls) == 8
    assert not lim.capped and lim.max_force <= threshold < lim.first_fail
    assert lim.first_fail - lim.max_force == pytest.approx(600.0 / 2 ** 7)
    assert lim.reason_above == f"fell at {lim.first_fail:g} N"


def test_push_limit_reports_a_survived_top_as_capped():
    trial, calls = _fake(1e9)
    lim = push_limit(trial, 600.0, 7)
    assert lim.capped and lim.max_force == 600.0 and math.isinf(lim.first_fail) and calls == [600.0]


def test_both_simulators_use_the_same_search_and_criterion(monkeypatch):
    pytest.importorskip("stlc.sim.limits")
    import stlc.loco.sweep as sweep
    import stlc.sim.limits as sim_limits

    assert sim_limits.push_limit is limits.push_limit and sim_limits.judge_recovery is limits.judge_recovery
    # the reduced sweep goes through the same function
    seen = []

    def spy(trial, f_max, iterations):
        seen.append((f_max, iterations))
        return limits.PushLimit(10.0, 20.0, False, 3, "why")

    monkeypatch.setattr(limits, "push_limit", spy)
    row = sweep.max_recoverable_force("alip", 90.0, 0.25, sweep.SweepConfig(f_max=80.0, iterations=2))
    assert seen == [(80.0, 2)] and row.max_force == 10.0 and row.reason_above == "why"


def test_a_cassie_run_is_judged_like_a_reduced_walk(gait, doc):
    """judge_run (Cassie) and evaluate_recovery (reduced) give the same verdict on the same trace,
    whatever the trace's start time (the Cassie trace starts when walking starts)."""
    pytest.importorskip("stlc.sim.limits")
    from stlc.sim.config import RunResult, SimConfig
    from stlc.sim.limits import judge_run

    for push in (Push(30.0, 0.0, 0.25), Push(150.0, 90.0, 0.25), Push(2000.0, 0.0, 0.25)):
        r = simulate(AlipFootPlacement(gait), gait, push)
        expect = evaluate_recovery(r, doc)
        t0 = 5.0
        trace = {"time": r.trace.time + t0, **r.trace.signals}
        run = RunResult(fell=r.fallen, fall_time=None, fall_reason=r.reason if r.fallen else "", sim_time=0.0,
                        wall_time=0.0, rtf=0.0, steps=[], trace=trace, push_time=r.push_window[0] + t0,
                        leg_contacts=int(r.collided), qp_failures=0, tracking={},
                        config=SimConfig(trace_dt=r.trace.dt))
        got = judge_run(run, doc, push.duration)
        assert got.success == expect.success and np.allclose(got.riem_at_keyframes, expect.riem_at_keyframes)
        if not r.fallen:
            assert got.reason == expect.reason


def test_judge_recovery_fails_a_simulator_failure_whatever_the_trace(gait, doc):
    r = simulate(AlipFootPlacement(gait), gait, Push(30.0, 0.0, 0.25))
    tr = r.trace
    ok = judge_recovery(tr.time, tr.signals, tr.dt, doc, r.push_window)
    bad = judge_recovery(tr.time, tr.signals, tr.dt, doc, r.push_window, failed=True, reason="leg contact")
    assert ok.success and not bad.success and bad.reason == "leg contact"


def test_one_push_for_both_simulators():
    p = Push.parse("150,90,0.25,0.1", after=2.0)
    assert (p.force, p.direction_deg, p.phase, p.duration, p.after, p.step) == (150.0, 90.0, 0.25, 0.1, 2.0, 2)
    assert np.allclose(p.vector(), (0.0, 150.0), atol=1e-12) and p.impulse == pytest.approx(15.0)
    from stlc.loco.reduced_sim import Push as ReducedPush

    assert ReducedPush is Push


def test_the_sweep_and_the_campaign_judge_with_the_same_spec(gait):
    """The reduced sweep's verdict spec is the campaign's protocol.spec (recovery.stl), which counts
    leg contact by the learned clearance and staying upright; a series without a collision model
    gets MpcConfig's default in both."""
    from pathlib import Path

    from stlc.campaign.settings import load_settings, model_settings
    from stlc.campaign.trials import mpc_options
    from stlc.loco import sweep
    from stlc.loco.mpc_config import MpcConfig
    from stlc.loco.spec import SPEC_DIR, resolve_spec_path

    settings = load_settings()
    assert Path(resolve_spec_path(settings["protocol"]["spec"])).resolve() == \
        (SPEC_DIR / sweep.RECOVERY_SPEC_FILE).resolve()
    assert {"no_leg_contact", "phi_upright", "phi_loco"} <= set(sweep._spec(gait).all_specs)
    view = model_settings(settings, "reduced")
    assert mpc_options(view, {"controller": "stl-mpc"})["collision"] == MpcConfig().collision
    assert sweep.SweepConfig().collision == MpcConfig().collision
