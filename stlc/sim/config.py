"""The closed loop's configuration (:class:`SimConfig`) and result (:class:`RunResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Union

import numpy as np

from stlc.loco.push import Push

__all__ = ["SimConfig", "RunResult", "stats_ms", "tracking_summary"]


@dataclass
class SimConfig:
    """Parameters of one closed-loop run."""

    planner: str = "alip"
    speed: float = 0.0
    duration: float = 10.0  # walking time [s] after settle + shift
    push: Optional[Push] = None
    settle: float = 1.5
    shift: float = 0.6
    com_height: float = 0.80
    period: float = 0.35
    width: float = 0.32
    swing_height: float = 0.09
    qp_every: int = 4  # QP at 500 Hz under the 2 kHz damping layer (2 = 1 kHz, 1 = 2 kHz); passivity: references at 500 Hz, law every tick
    planner_rate: float = 30.0
    trace_dt: float = 0.01
    touchdown_force: float = 40.0  # [N] swing-foot normal force that declares touchdown
    touchdown_force_late: float = 5.0  # [N] the same once the planned step time has passed
    fall_height: float = 0.55
    fall_tilt: float = 0.7
    stop_on_fall: bool = True
    record_frames: Optional[object] = None  # callable(model, data) per frame time, for video
    frame_dt: float = 1.0 / 30.0
    progress: bool = False
    gains: Optional[object] = None  # stlc.sim.wbc.WbcGains; None: the defaults
    trace_from_start: bool = False  # also record settle + shift (the specs expect walking only)
    pivot: str = "ankle"  # stance-foot point for the planner and the trace: "ankle" or "center"
    record_timing: bool = False  # keep every QP solve time in RunResult.timing
    check_spec: bool = True  # run check_trace on the trace at the end (verdict + robustness)
    monitor: Optional[str] = None  # "online": watch the spec sample by sample while running (stlc.online)
    stop_on_violation: bool = True  # with monitor="online": end the run at the first sure violation
    steps_after: Optional[int] = None  # with a push: stop this many touchdowns after the push ends
    # the whole-body controller: "passivity" (stlc.sim.passivity.PassivityController, its law every 0.5 ms)
    # or "qp" (stlc.sim.wbc.WholeBodyController at 2000 / qp_every Hz under a 2 kHz damping layer); see
    # stlc.sim.components.make_wbc. passivity is the default because it walks better and faster in the
    # same runs (README_sim.md, "The passivity-based controller": lower CoM height and touchdown errors,
    # no fall at 1.0 m/s where the QP falls, several times the QP's real-time factor at 2 kHz)
    wbc: str = "passivity"
    # when a plan takes effect: 0 at once (the planner is free), a number of seconds after the state it
    # was planned from, or "measured": after the planner's measured wall time for that call
    planner_latency: Union[str, float] = 0.0
    # with a fixed planner_latency > 0: solve in a child process while the loop simulates the latency
    # (stlc.sim.planner_process; the same plans, less wall time where a core is free); ignored otherwise
    planner_process: bool = False
    # > 0: the speed command rises from 0 to `speed` at this rate [m/s^2] from the start of walking (for
    # planners with a (vx, vy) `speed` attribute, i.e. ALIP); 0: the full command at once
    speed_ramp: float = 0.0


@dataclass
class RunResult:
    fell: bool
    fall_time: Optional[float]
    fall_reason: str
    sim_time: float
    wall_time: float
    rtf: float
    steps: list
    trace: dict
    push_time: Optional[float]
    leg_contacts: int
    qp_failures: int
    tracking: dict
    check: dict = field(default_factory=dict)
    config: Optional[SimConfig] = None
    monitor: dict = field(default_factory=dict)  # the online watch's verdict (monitor="online")
    timing: dict = field(default_factory=dict)  # planner_s, qp_s: per-call wall times [s]
    planner_stats: dict = field(default_factory=dict)
    planner_overruns: int = 0  # planner calls whose measured solve time exceeded planner_budget_s
    planner_budget_s: float = 1.0 / 30.0  # the planner's period (1 / SimConfig.planner_rate)
    stopped_at: Optional[float] = None  # the simulated time a run(stop=...) ended it early

    @property
    def recovered(self) -> bool:
        return not self.fell

    def summary(self) -> dict:
        return {
            "fell": self.fell, "fall_time": self.fall_time, "fall_reason": self.fall_reason,
            "sim_time": round(self.sim_time, 4), "wall_time": round(self.wall_time, 3), "rtf": round(self.rtf, 3),
            "rtf_cpu": round(float(self.timing.get("rtf_cpu", float("nan"))), 3),
            "n_steps": len(self.steps), "push_time": self.push_time, "leg_contacts": self.leg_contacts,
            "qp_failures": self.qp_failures, "tracking": self.tracking,
            "verdict": self.check.get("verdict"), "robustness": self.check.get("robustness"),
            "check_note": self.check.get("note"),
            "planner_ms": stats_ms(self.timing.get("planner_s")),
            "planner_stats": self.planner_stats,
            "planner_overruns": self.planner_overruns, "planner_budget_s": round(self.planner_budget_s, 6),
            "planner_latency": None if self.config is None else self.config.planner_latency,
            "wbc": None if self.config is None else self.config.wbc,
        }


def stats_ms(a) -> Optional[dict]:
    if a is None or len(a) == 0:
        return None
    a = np.asarray(a) * 1e3
    return {"median": round(float(np.median(a)), 3), "p95": round(float(np.percentile(a, 95)), 3),
            "max": round(float(np.max(a)), 3), "n": int(len(a))}


def tracking_summary(trace: dict, steps: list, td_err: list, err_h: list, err_ori: list) -> dict:
    """RunResult.tracking: CoM height and pelvis tilt RMS, touchdown errors, step duration, speed."""
    return {
        "com_height_rms_m": float(np.sqrt(np.mean(np.square(err_h)))) if err_h else None,
        "pelvis_tilt_rms_deg": float(np.degrees(np.sqrt(np.mean(np.square(err_ori))))) if err_ori else None,
        "touchdown_error_mean_m": float(np.mean(td_err)) if td_err else None,
        "touchdown_error_max_m": float(np.max(td_err)) if td_err else None,
        "step_duration_mean_s": float(np.mean([s["duration"] for s in steps])) if steps else None,
        "walk_speed_mps": float((trace["com_x"][-1] - trace["com_x"][0]) / (trace["time"][-1] - trace["time"][0]))
        if len(trace["time"]) > 10 else None,
    }
