"""The campaign's trial on Cassie in MuJoCo, through the simulator's public functions
(:func:`stlc.sim.run.simulate` with a planner object, :func:`stlc.sim.limits.judge_run`).

The planners are built here from the campaign's one gait, so both controllers get the same step time,
width, speed and step box: :class:`stlc.sim.planner.ALIPPlanner` with the box's ``max_step`` /
``min_width`` / ``max_width`` (its own defaults, 0.55 m and 0.18 m, differ from the MPC's), and
:class:`stlc.sim.planner.StlMpcPlanner` (whose box is :class:`stlc.loco.lipm.Gait`'s defaults; the
simulator offers no way to pass another, so a settings file with another box is refused).
"ALIP + estimate" is ``EstimatingALIP`` (:func:`estimating_alip_class`): ALIPPlanner planning from the state that the shared push
estimate predicts (:class:`stlc.loco.observer.PushEstimator`).

Every trial of a series starts from one warm-up per worker (:class:`stlc.sim.fork.PushFork`: the
walk up to the start of the pushed stance does not depend on the push, so it is simulated once and
copied; the runs equal full simulations sample by sample, and a trial costs 40-80 % less).

The simulator's trace carries ``pelvis_tilt`` (for ``phi_upright``) and ``swing_z`` (for the learned leg
clearance) beside signals.stl's (:data:`stlc.sim.trace.EXTRA_SIGNALS`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .trials import cached, estimator, loco_doc, mpc_options

__all__ = ["cassie_fork", "cassie_run", "cassie_trial", "cassie_unpushed", "estimating_alip_class", "sure_failure_stop"]


def estimating_alip_class():
    """:class:`stlc.sim.planner.ALIPPlanner` with the shared push estimate ("ALIP + estimate")."""
    from stlc.sim.planner import ALIPPlanner

    class EstimatingALIP(ALIPPlanner):
        """ALIPPlanner on the state the estimated push leaves after ``persist`` more seconds: CoM
        offset and velocity from the LIPM flow with the estimate, the angular momentum about the
        contact moved by m H dv (L_y = m H v_x, L_x = -m H v_y), the time in the step advanced."""

        estimator = None

        def reset(self) -> None:
            super().reset()
            if self.estimator is not None:
                self.estimator.reset()

        def plan(self, state, t):
            a = self.estimator.update(state) if self.estimator is not None else None
            if a is None:
                return super().plan(state, t)
            t_left = self.period - state.t_step
            p, v, t_rest = self.estimator.predict(state.p, state.v, a, t_left)
            L = state.ang_mom
            if L is not None:
                dv = v - np.asarray(state.v, float)
                L = np.asarray(L, float) + state.mass * self.com_height * np.array([-dv[1], dv[0]])
            return super().plan(dataclasses.replace(state, p=p, v=v, ang_mom=L,
                                                    t_step=self.period - t_rest), t)

    return EstimatingALIP


def cassie_planner(view: dict, series_name: str, digest: str):
    """The series' ``stlc.sim`` planner on this worker (built once per settings hash) and its gait."""
    from stlc.loco.lipm import Gait

    from .settings import make_gait

    series = view["series"][series_name]
    gait = make_gait(view)

    def build():
        from stlc.sim.planner import ALIPPlanner, StlMpcPlanner

        if series["controller"] == "stl-mpc":
            base = Gait()
            box = ("step_max_x", "width_max", "width_min", "cross_max")
            if any(getattr(gait, k) != getattr(base, k) for k in box):
                raise ValueError("the Cassie STL-MPC's step box is stlc.loco.lipm.Gait's default; stlc.sim offers no "
                                 "way to set another (StlMpcPlanner takes no gait)")
            return StlMpcPlanner(speed=gait.v_des, com_height=gait.H, period=gait.T, width=gait.width,
                                 **mpc_options(view, series))
        cls = estimating_alip_class() if series.get("estimate") else ALIPPlanner
        pl = cls(speed=(gait.v_des, 0.0), com_height=gait.H, period=gait.T, width=gait.width,
                 max_step=gait.step_max_x, min_width=gait.width_min, max_width=gait.width_max)
        if series.get("estimate"):
            pl.estimator = estimator(view, gait.w)
        return pl

    return cached(("cassie", digest, series_name), build), gait


def _config(view: dict, series_name: str, gait, push, duration: float):
    from stlc.sim.config import SimConfig

    ms = view["model_settings"]
    return SimConfig(planner=view["series"][series_name]["controller"], speed=gait.v_des, duration=duration, push=push, com_height=gait.H,
                     period=gait.T, width=gait.width, wbc=str(ms["wbc"]), check_spec=False,
                     planner_latency=float(ms.get("planner_latency", 0.0)))


def _model():
    from stlc.sim.scene import build_model

    return cached(("cassie-model",), build_model)


def cassie_run(view: dict, digest: str, series_name: str, direction: float, phase: float, force: float,
               record_frames=None, frame_dt: float | None = None):
    """(:class:`stlc.sim.config.RunResult`, gait) of one pushed walk on Cassie (``record_frames``, called
    every ``frame_dt``: a :class:`stlc.sim.render.FrameRecorder` for a video; rendering does not change
    the run)."""
    from stlc.loco.push import Push
    from stlc.sim.run import simulate

    planner, gait = cassie_planner(view, series_name, digest)
    ms, proto = view["model_settings"], view["protocol"]
    push = Push(force, direction, phase, float(proto["push_duration"]), after=float(ms["after"]))
    cfg = _config(view, series_name, gait, push, float(ms["after"]) + float(ms["walk_after"]))
    cfg.record_frames = record_frames
    if frame_dt is not None:
        cfg.frame_dt = frame_dt
    return simulate(cfg, planner=planner, model=_model()), gait


def cassie_fork(view: dict, digest: str, series_name: str):
    """The series' :class:`stlc.sim.fork.PushFork` on this worker (its warm-up simulated once)."""
    from stlc.sim.fork import PushFork

    def build():
        planner, gait = cassie_planner(view, series_name, digest)
        ms = view["model_settings"]
        cfg = _config(view, series_name, gait, None, float(ms["after"]) + float(ms["walk_after"]))
        return PushFork(cfg, planner=planner, model=_model(), after=float(ms["after"]))

    return cached(("cassie-fork", digest, series_name), build)


def cassie_trial(view: dict, digest: str, series_name: str, direction: float, phase: float, force: float):
    """(verdict, extra) of one pushed walk on Cassie, from the series' warm-up (:func:`cassie_fork`).
    ``extra`` counts the planner's solves that took longer than its 30 Hz period (their plans still
    take effect after the fixed ``planner_latency``) and gives their 95th percentile, over the whole
    walk (the warm-up's solves as timed once, on the worker that made the fork), and the STL-MPC's
    relaxed and fallback plans. A walk whose verdict is already a sure failure ends there
    (:func:`sure_failure_stop`; ``extra["stopped_at"]``, the simulated time, else nan): the same
    verdict, for a fraction of the simulation."""
    from stlc.loco.limits import Recovery
    from stlc.loco.mpc_config import FALLBACKS, RELAXED
    from stlc.loco.push import Push
    from stlc.sim.limits import judge_run
    from stlc.sim.plant import SimulationUnstable

    ms, proto = view["model_settings"], view["protocol"]
    push = Push(force, direction, phase, float(proto["push_duration"]), after=float(ms["after"]))
    gait = cassie_planner(view, series_name, digest)[1]
    doc = loco_doc(view, gait.w, dict(ms.get("region") or {}))
    fork = cassie_fork(view, digest, series_name)
    stop = sure_failure_stop(doc, fork.cfg.trace_dt, push.duration, int(proto["recovery_steps"]))
    try:
        r = fork.run(push, stop=stop)
    except SimulationUnstable as exc:
        return Recovery(False, f"simulation unstable: {exc}", math.nan, math.nan, []), {"sim_time": math.nan}
    verdict = judge_run(r, doc, float(proto["push_duration"]))
    solves = np.asarray(r.timing.get("planner_s", []), float)
    # the STL-MPC's fallbacks (stlc.loco.mpc): how often the spec was infeasible ("relaxed") and worse
    fallbacks = {f"planner_{k}": int(v) for k, v in (r.planner_stats or {}).items()
                 if k in RELAXED + FALLBACKS}
    return verdict, {"sim_time": float(r.sim_time), "steps": len(r.steps), "rtf": float(r.rtf),
                     "stopped_at": math.nan if r.stopped_at is None else float(r.stopped_at),
                     "planner_overruns": int(r.planner_overruns),
                     "planner_p95_ms": float(np.percentile(solves, 95) * 1e3) if solves.size else math.nan,
                     **fallbacks}


def sure_failure_stop(doc, dt: float, push_duration: float, recovery_steps: int):
    """A ``stop`` for :meth:`stlc.sim.loop.ClosedLoop.run`: True once the walk's verdict by ``doc`` is
    a sure failure -- a MuJoCo leg-leg contact, or :class:`stlc.loco.limits.FailureWatch` on the
    samples recorded since its last call (the verdict then names the failure)."""
    from stlc.loco.limits import FailureWatch

    watch = FailureWatch(doc, dt, recovery_steps)
    seen = 0

    def stop(loop) -> bool:
        nonlocal seen
        if loop.leg_contacts > 0:
            return True
        tr = loop.trace
        n = len(tr["time"])
        if n == seen:
            return False
        push = None if loop.push_time is None else (loop.push_time, loop.push_time + push_duration)
        reason = watch.update(np.asarray(tr["time"][seen:n]), {k: np.asarray(tr[k][seen:n]) for k in doc.signals},
                              push)
        seen = n
        return bool(reason)

    return stop


def cassie_unpushed(view: dict, digest: str, series_name: str):
    """(trace, touchdown times) of an unpushed Cassie walk of ``after + walk_after`` seconds."""
    from stlc.sim.run import simulate

    planner, gait = cassie_planner(view, series_name, digest)
    ms = view["model_settings"]
    r = simulate(_config(view, series_name, gait, None, float(ms["after"]) + float(ms["walk_after"])),
                 planner=planner, model=_model())
    td = np.asarray([s.get("t_touchdown", s.get("time", math.nan)) for s in r.steps], float)
    return r.trace, td
