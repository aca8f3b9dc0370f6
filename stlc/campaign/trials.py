"""One pushed walk of the campaign, as a worker runs it: :func:`run_trial` -> a record (a dict).

Both models build their controllers from the same settings view (:mod:`stlc.campaign.settings`):
one :class:`stlc.loco.lipm.Gait` (step time, width, speed, step box) for both controllers, and the
push estimate of ``[estimate.<model>]`` for the STL-MPC (its ``MpcConfig.disturbance_*`` and
``push_persist``) and for "ALIP + estimate" (:class:`stlc.loco.observer.PushEstimator`). The verdict
is :func:`stlc.loco.limits.judge_recovery` with the protocol's spec file (``recovery.stl``: phi_loco,
staying upright and no leg contact by the learned leg clearance). Controllers, specs and the Cassie model are built once per worker process and
settings hash (the STL-MPC's compiled NLP is cached on disk).

A simulation that blows up numerically under a huge push counts as not recovered (its reason says
so); any other exception is a bug and reaches the engine.
"""

from __future__ import annotations

import time

__all__ = ["loco_doc", "reduced_controller", "run_trial", "unpushed_run"]

_CACHE: dict = {}


def cached(key, build):
    """``build()`` once per worker process and ``key`` (the controllers a worker reuses across tasks)."""
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def loco_doc(view: dict, w: float, params: dict | None = None):
    """The compiled spec of the protocol (``protocol.spec``) with ``w`` and ``params``."""
    from stlc.loco.spec import load_loco_spec

    key = ("doc", view["protocol"]["spec"], round(w, 9), tuple(sorted((params or {}).items())))
    return cached(key, lambda: load_loco_spec(path=view["protocol"]["spec"], params=params, w=w))


def mpc_options(view: dict, series: dict) -> dict:
    """The STL-MPC's MpcConfig fields that the settings fix (the estimate is the shared one; a series
    without ``collision`` gets MpcConfig's default); a series' ``mpc`` table sets any further field
    (how :mod:`stlc.campaign.tuning` tries a variant: the series' hash then covers it) and on Cassie
    also :class:`stlc.sim.planner.StlMpcPlanner`'s own arguments (e.g. ``swing_speed``), which
    receives these options."""
    from stlc.loco.mpc_config import MpcConfig

    est = view["estimate"]
    return {"allow_cross": bool(series.get("allow_cross", True)),
            "collision": str(series.get("collision", MpcConfig.collision)),
            "disturbance_accel": float(est["threshold"]), "disturbance_settle": float(est["settle"]),
            "push_persist": float(est["persist"]),
            # the plan's recovery window is the verdict's (MpcConfig.recovery_steps)
            "recovery_steps": int(view["protocol"]["recovery_steps"]), **dict(series.get("mpc") or {})}


def estimator(view: dict, w: float):
    from stlc.loco.observer import PushEstimator

    est = view["estimate"]
    return PushEstimator(w, threshold=est["threshold"], settle=est["settle"], persist=est["persist"])


def reduced_controller(view: dict, series_name: str, digest: str):
    """The reduced model's controller of a series (built once per worker)."""
    from .settings import make_gait

    series = view["series"][series_name]
    gait = make_gait(view)

    def build():
        from stlc.loco.alip import AlipFootPlacement

        if series["controller"] == "alip":
            return AlipFootPlacement(gait, estimator=estimator(view, gait.w) if series.get("estimate") else None)
        from stlc.loco.mpc import MpcConfig, StlMpc

        return StlMpc(gait, MpcConfig(**mpc_options(view, series)))

    return cached(("reduced", digest, series_name), build), gait


def _reduced(view, series_name, direction, phase, force, digest):
    from stlc.loco.reduced_sim import Push, evaluate_recovery, simulate

    ctrl, gait = reduced_controller(view, series_name, digest)
    proto, ms = view["protocol"], view["model_settings"]
    res = simulate(ctrl, gait, Push(force, direction, phase, proto["push_duration"]),
                   steps_after_push=int(ms["steps_after_push"]), max_time=float(ms["max_time"]))
    verdict = evaluate_recovery(res, loco_doc(view, gait.w), proto["recovery_steps"], proto["walk_on_keyframes"])
    return verdict, {"sim_time": float(res.trace.time[-1]), "steps": len(res.touchdown_times)}


def run_trial(view: dict, digest: str, series_name: str, direction: float, phase: float, force: float) -> dict:
    """One simulation's record (see :mod:`stlc.campaign.store`)."""
    import os
    import socket

    t0, c0 = time.perf_counter(), time.process_time()
    if view["model"] == "reduced":
        verdict, extra = _reduced(view, series_name, direction, phase, force, digest)
    else:
        from .cassie import cassie_trial

        verdict, extra = cassie_trial(view, digest, series_name, direction, phase, force)
    return {
        "model": view["model"], "series": series_name, "controller": view["series"][series_name]["controller"],
        "direction_deg": float(direction), "phase": float(phase), "force_N": float(force),
        "impulse_Ns": float(force) * view["protocol"]["push_duration"], "settings_hash": digest,
        "success": bool(verdict.success), "reason": verdict.reason, "rho_loco_after_push": verdict.rho_loco_after_push,
        "rho_foot": verdict.rho_foot, "rho_upright": verdict.rho_upright,
        "rho_legs": verdict.rho_legs, "phi_step_at_keyframes": verdict.riem_at_keyframes,
        "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
        "worker": f"{socket.gethostname()}:{os.getpid()}", **extra,
    }


def unpushed_run(view: dict, digest: str, series_name: str) -> dict:
    """An unpushed walk's measured speed and step time (and, on Cassie, its keyframes for the region
    fit): the same gait for both controllers is checked here, not assumed."""
    import numpy as np

    if view["model"] == "reduced":
        from stlc.loco.reduced_sim import simulate

        ctrl, gait = reduced_controller(view, series_name, digest)
        res = simulate(ctrl, gait, None, steps_after_push=8, max_time=float(view["model_settings"]["max_time"]))
        tr, td = res.trace.signals, np.asarray(res.touchdown_times)
        t = res.trace.time
    else:
        from .cassie import cassie_unpushed

        tr, td = cassie_unpushed(view, digest, series_name)
        t = tr["time"]
    kf = np.flatnonzero(np.asarray(tr["keyframe"]) > 0.5)
    half = len(t) // 3   # the settled part: the last two thirds
    return {"series": series_name, "speed_mps": float((tr["com_x"][-1] - tr["com_x"][half]) / (t[-1] - t[half])),
            "step_time_s": float(np.median(np.diff(td[td >= t[half]]))) if np.sum(td >= t[half]) > 2 else float("nan"),
            "sigma_x": [float(tr["sigma_x"][k]) for k in kf if k >= half],
            "sigma_y": [float(tr["sigma_y"][k]) for k in kf if k >= half]}
