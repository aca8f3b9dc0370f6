"""The push-recovery protocol on Cassie (brief section 6), with the reduced sweep's search and
success criterion (:mod:`stlc.loco.limits`): the simulator is the only difference.

:func:`cassie_trial` is one pushed walk judged by :func:`stlc.loco.limits.judge_recovery` (no fall, no
leg-leg contact, every foothold on the treadmill, a keyframe back in the Riemannian region within the
push's first two steps -- the touchdowns after its start, :func:`stlc.loco.limits.recovery_keyframes` --
and walking on); :func:`find_push_limit` is :func:`stlc.loco.limits.push_limit`
over it, :func:`push_sweep` that for every (planner, phase, direction).

``criterion`` (all three functions): ``"spec"`` (the default) is the reduced sweep's criterion above;
``"physical"`` is the plain physical one, for comparing low-level controllers on a gait that the
Riemannian region was not fitted to (the Cassie ALIP gait's keyframes sit just outside it, so under
``"spec"`` it fails even a 1 N push): no fall, no leg-leg contact, and walking on for ``walk_on``
(2 s) after the push ends (:func:`judge_physical`).
"""
from __future__ import annotations

import math

from stlc.loco.limits import Recovery, judge_recovery, push_limit
from stlc.loco.push import Push
from stlc.loco.spec import load_loco_spec

from .config import RunResult, SimConfig
from .run import simulate

__all__ = ["cassie_trial", "judge_run", "judge_physical", "find_push_limit", "push_sweep", "CRITERIA"]

CRITERIA = ("spec", "physical")


def judge_physical(r: RunResult, push_duration: float, walk_on: float = 2.0) -> Recovery:
    """The physical criterion: the push was applied, no fall, no leg-leg contact, and the run walked on
    for ``walk_on`` seconds after the push ended (the trial must be long enough: :func:`cassie_trial`
    makes it so)."""
    nan = math.nan
    if r.push_time is None:
        return Recovery(False, "the push was never applied", nan, nan, [])
    if r.fell:
        return Recovery(False, r.fall_reason, nan, nan, [])
    if r.leg_contacts:
        return Recovery(False, f"{r.leg_contacts} leg-leg contacts", nan, nan, [])
    end = r.push_time + push_duration + walk_on
    if r.sim_time < end - 1e-9:
        return Recovery(False, f"the run ended {end - r.sim_time:.2f} s before {walk_on:g} s of walking on", nan, nan, [])
    return Recovery(True, "recovered (physical: no fall, no leg contact, walked on)", nan, nan, [])


def judge_run(r: RunResult, doc, push_duration: float) -> Recovery:
    """:func:`stlc.loco.limits.judge_recovery` of a Cassie run (its trace starts when walking starts)."""
    tr = r.trace
    failed = r.fell or r.leg_contacts > 0
    reason = r.fall_reason if r.fell else (f"{r.leg_contacts} leg-leg contacts" if r.leg_contacts else "")
    if r.push_time is None:
        return Recovery(False, "the push was never applied", math.nan, math.nan, [])
    missing = [k for k in doc.signals if k not in tr]
    if missing:  # a spec that reads what this simulator does not record: say so, not a KeyError
        raise ValueError(f"the judged spec reads {', '.join(missing)}, which the Cassie trace does not record "
                         f"(it has {', '.join(sorted(tr))})")
    signals = {k: tr[k] for k in doc.signals}
    dt = r.config.trace_dt if r.config is not None else float(tr["time"][1] - tr["time"][0])
    return judge_recovery(tr["time"], signals, dt, doc, (r.push_time, r.push_time + push_duration),
                          failed=failed, reason=reason)


def cassie_trial(force: float, direction_deg: float, phase: float = 0.25, speed: float = 0.3,
                 push_duration: float = 0.1, after: float = 2.0, walk_after: float = 4.0, model=None,
                 planner_name: str = "alip", doc=None, criterion: str = "spec", walk_on: float = 2.0,
                 **config) -> Recovery:
    """One pushed walk on Cassie (``after`` + ``walk_after`` seconds of walking), judged by ``criterion``
    (module docstring); ``config``: more :class:`SimConfig` fields (e.g. ``wbc="passivity"``)."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if criterion == "physical":  # the push starts within ~2.3 steps of `after`: room for walk_on after it
        walk_after = max(walk_after, 1.1 * (2.0 + phase) * SimConfig().period + push_duration + walk_on + 0.05)
    cfg = SimConfig(planner=planner_name, speed=speed, duration=after + walk_after, check_spec=False,
                    push=Push(force, direction_deg, phase, push_duration, after=after), **config)
    if criterion == "physical":
        return judge_physical(simulate(cfg, model=model), push_duration, walk_on)
    if doc is None:
        from .planner import GRAVITY

        doc = load_loco_spec(w=math.sqrt(GRAVITY / cfg.com_height))
    return judge_run(simulate(cfg, model=model), doc, push_duration)


def find_push_limit(direction_deg: float, phase: float = 0.25, speed: float = 0.3, push_duration: float = 0.1,
                    f_hi: float = 400.0, iterations: int = 6, after: float = 2.0, walk_after: float = 4.0,
                    model=None, planner_name: str = "alip", criterion: str = "spec", **config) -> dict:
    """Largest recoverable push force: :func:`stlc.loco.limits.push_limit` on [0, f_hi] with
    :func:`cassie_trial` (``f_hi`` is tried first: ``capped`` when it is recovered). Returns the
    bracket ``max_force_N`` (recovered) / ``first_fail_N`` and the impulse. Cost: up to
    ``iterations + 1`` closed-loop runs of about 2.2 + after + walk_after simulated seconds.
    ``criterion``: "spec" or "physical" (module docstring); ``config``: more SimConfig fields."""
    from .planner import GRAVITY
    from .scene import build_model

    m = model if model is not None else build_model()
    doc = load_loco_spec(w=math.sqrt(GRAVITY / SimConfig().com_height))
    lim = push_limit(lambda f: cassie_trial(f, direction_deg, phase, speed, push_duration, after, walk_after,
                                            model=m, planner_name=planner_name, doc=doc, criterion=criterion,
                                            **config), f_hi, iterations)
    return {"criterion": criterion, "wbc": config.get("wbc", SimConfig().wbc), "direction_deg": direction_deg, "phase": phase, "speed": speed, "max_force_N": lim.max_force,
            "first_fail_N": lim.first_fail, "capped": lim.capped, "simulations": lim.simulations,
            "reason_above": lim.reason_above, "impulse_Ns": lim.max_force * push_duration}


def push_sweep(directions=tuple(range(0, 360, 30)), phases=(0.25,), planners=("alip",), speed: float = 0.3,
               push_duration: float = 0.1, f_hi: float = 400.0, iterations: int = 5, model=None,
               progress=None, criterion: str = "spec", **config) -> list:
    """The push-recovery protocol of brief section 6: :func:`find_push_limit` for every
    (planner, phase, direction); returns a list of its result dicts with ``planner`` added.
    ``progress``: optional callable(dict) called after each limit (e.g. to print it)."""
    from .scene import build_model

    m = model if model is not None else build_model()
    out = []
    for pl in planners:
        for ph in phases:
            for dr in directions:
                res = find_push_limit(float(dr), phase=float(ph), speed=speed, push_duration=push_duration,
                                      f_hi=f_hi, iterations=iterations, model=m, planner_name=pl,
                                      criterion=criterion, **config)
                res["planner"] = pl
                out.append(res)
                if progress is not None:
                    progress(res)
    return out
