"""Running the Cassie closed loop: :func:`simulate` (one run of :class:`stlc.sim.loop.ClosedLoop`).

The pieces live in small modules, re-exported here for callers of ``stlc.sim.run``:
:mod:`stlc.sim.config` (:class:`SimConfig`, :class:`RunResult`), :mod:`stlc.sim.loop` (the closed
loop, one method per phase), :mod:`stlc.sim.plant` (Cassie in MuJoCo), :mod:`stlc.sim.components`
(the planner and whole-body controller by name), :mod:`stlc.sim.swing` (reference trajectories),
:mod:`stlc.sim.trace` (the trace's columns, CSV and spec check) and :mod:`stlc.sim.limits` (the push
protocol: :func:`find_push_limit`, :func:`push_sweep`). :class:`Push` is :class:`stlc.loco.push.Push`.
"""
from __future__ import annotations

from stlc.loco.push import Push

from .components import WBC_CLASSES, make_planner, make_wbc
from .config import RunResult, SimConfig
from .loop import ClosedLoop
from .plant import SimulationUnstable
from .trace import DEFAULT_SPEC_FILE, DEFAULT_SPEC_NAME, EXTRA_SIGNALS, check_trace, write_trace_csv

__all__ = ["TRACE_SIGNALS", "EXTRA_SIGNALS", "Push", "SimConfig", "RunResult", "simulate", "SimulationUnstable",
           "check_trace", "write_trace_csv", "make_planner", "make_wbc", "WBC_CLASSES", "ClosedLoop",
           "DEFAULT_SPEC_FILE", "DEFAULT_SPEC_NAME", "find_push_limit", "push_sweep"]


def simulate(cfg: SimConfig, planner=None, model=None) -> RunResult:
    """Run the closed loop (:mod:`stlc.sim.loop`) and return a :class:`RunResult`."""
    return ClosedLoop(cfg, planner=planner, model=model).run()


def __getattr__(name):
    # TRACE_SIGNALS reads specs/loco/signals.stl on first use; the push protocol imports this module
    if name == "TRACE_SIGNALS":
        from stlc.loco.spec import signal_names

        return signal_names()
    if name in ("find_push_limit", "push_sweep", "cassie_trial"):
        from . import limits

        return getattr(limits, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
