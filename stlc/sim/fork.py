"""Many pushes from one warm-up: the closed loop's state copied at the start of the pushed stance.

A push of :class:`stlc.loco.push.Push` acts in the first left stance that begins at least
``push.after`` seconds into walking, ``phase`` nominal step times after its touchdown. Until that
touchdown the run does not read the push at all (its force, direction and phase enter only in
:meth:`ClosedLoop.push_start`), and the loop is deterministic (MuJoCo, the controllers, a planner
whose plans take effect after a *fixed* latency). So the state x(t_s) at the end of the tick in which
that stance begins is the same for every push with that ``after``, and for every push P the run

    x(0) --warm-up--> x(t_s) --P--> x(T)

can start from a copy of x(t_s). :class:`PushFork` simulates the warm-up once (start-up, ~2.3 s, plus
``after`` seconds of walking: more than half of a campaign trial) and every :meth:`PushFork.run`
continues a deep copy of the loop: MuJoCo's data, the whole-body controller, the planner (its warm
start, its push estimator, the plans still in flight), the trace so far. The MuJoCo model is shared,
not copied (nothing writes to it). The result equals :func:`stlc.sim.run.simulate` with the same push
sample by sample (``tests/sim/test_fork.py``).

Not forkable, so refused: a measured planner latency (the plans' timing depends on the wall clock),
a planner in its own process (its state is in another process), per-run frame recording (the frames
before the fork are gone), and ``after <= 0`` (the pushed stance would be the first, which begins in
the same tick as walking).
"""
from __future__ import annotations

import copy
import dataclasses
import time

from .config import RunResult, SimConfig
from .loop import ClosedLoop
from .plant import LEFT

__all__ = ["PushFork"]


class PushFork:
    """``PushFork(cfg, planner, model, after=...)`` walks ``cfg`` (its push, if any, is ignored) up to
    the start of the first left stance ``after`` seconds into walking; ``run(push)`` is then the
    :class:`RunResult` of ``cfg`` with ``push`` (whose ``after`` must be the same).

    The warm-up's own wall time is not in a run's ``wall_time`` / real-time factor (they measure the
    simulated time after the fork); ``warmup_wall_s`` holds it.
    """

    def __init__(self, cfg: SimConfig, planner=None, model=None, *, after: float):
        if not after > 0:
            raise ValueError("PushFork needs a push start after > 0 s of walking")
        if isinstance(cfg.planner_latency, str):
            raise ValueError("PushFork needs a fixed planner_latency: a measured one makes each run differ")
        if cfg.planner_process or cfg.record_frames is not None:
            raise ValueError("PushFork runs the planner in this process and records no frames")
        self.cfg, self.after = dataclasses.replace(cfg, push=None), float(after)
        # the loop owns a copy of the planner: the caller's (often a cached one) may walk other runs
        loop = ClosedLoop(self.cfg, planner=copy.deepcopy(planner), model=model)
        self._model = loop.m
        t0 = time.perf_counter()
        k = 0
        while k < loop.n_total:
            more = loop.tick(k)
            if not more or self._at_fork(loop):
                break
            k += 1
        self.warmup_wall_s = time.perf_counter() - t0
        self.k = k          # the last tick of the warm-up
        self.ended = not more  # the walk ended (a fall) before the pushed stance: every run is this one
        self.loop = loop

    def _at_fork(self, loop: ClosedLoop) -> bool:
        return (loop.phase == "walk" and loop.swing_ref is not None and loop.stance == LEFT
                and loop.walk_start is not None and loop.t_td - loop.walk_start >= self.after)

    def _shared(self) -> dict:
        """deepcopy's memo: what the copies share (the model, the ``mujoco`` module the plant keeps)."""
        import mujoco

        return {id(self._model): self._model, id(mujoco): mujoco}

    def run(self, push, stop=None, stop_every: int = 500) -> RunResult:
        """The run of the fork's configuration with ``push`` (whose ``after`` must be the fork's);
        ``stop``, ``stop_every``: :meth:`stlc.sim.loop.ClosedLoop.run`'s."""
        if push is not None and abs(push.after - self.after) > 1e-12:
            raise ValueError(f"this fork starts pushes {self.after} s into walking, not {push.after}")
        loop = copy.deepcopy(self.loop, self._shared())
        loop.cfg = dataclasses.replace(self.cfg, push=push)
        if self.ended:
            return loop.run(start=loop.n_total)
        return loop.run(start=self.k + 1, stop=stop, stop_every=stop_every)
