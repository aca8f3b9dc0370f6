"""The planner in its own process, beside the 2 kHz loop, as on the robot.

On Cassie the MPC runs at 30 Hz on its own computer while the low-level controller runs at 2 kHz. With a
fixed planner latency ``L`` (``SimConfig.planner_latency``, e.g. the 33 ms budget) a plan made from the
state at simulated time ``t`` is needed only at ``t + L``, so the solve can run while the loop simulates
``[t, t + L)``: the loop sends the state (:meth:`PlannerProcess.submit`) and collects the plan when it
falls due (:meth:`PlannerProcess.result`), waiting only if the solve is not done by then. On a machine
with a core to spare the wall time of a run is then about ``max(loop, planner)`` instead of their sum.

The plans are the in-process run's, bit for bit: the child owns the only planner (forked from the
parent's, so its state and warm starts are the parent's at the fork), it serves the requests one at a
time in the order they were sent, and nothing it computes depends on the wall clock. Only the timing
changes (tests/sim: test_planner_process_same_run). A ``measured`` latency needs the solve time before
the plan's effect time is known, so it stays in-process; so does a run inside a daemonic process (a
multiprocessing or Dask worker may not have children) or on a platform without ``fork``.
"""
from __future__ import annotations

import multiprocessing as mp
import time
import weakref

__all__ = ["PlannerProcess", "can_fork"]


def can_fork() -> bool:
    """True where a planner process can be started from here (``fork`` exists, this process is not daemonic)."""
    return "fork" in mp.get_all_start_methods() and not mp.current_process().daemon


def _serve(planner, conn):
    """The child's loop: ``("plan", rid, state, t, speed)`` -> ``(rid, plan, seconds, error)``;
    ``("stats",)`` -> the planner's ``stats``; ``("close",)`` ends it."""
    while True:
        try:
            msg = conn.recv()
        except EOFError:  # the parent is gone
            return
        if msg[0] == "close":
            return
        if msg[0] == "stats":
            conn.send(getattr(planner, "stats", None))
            continue
        _, rid, state, t, speed = msg
        if speed is not None:
            planner.speed = speed
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            plan, err = planner.plan(state, t), None
        except Exception as exc:  # sent back and raised in the parent, where the run's handling is
            plan, err = None, exc
        took, cpu = time.perf_counter() - t0, time.process_time() - c0
        try:
            conn.send((rid, plan, took, cpu, err))
        except Exception as exc:  # an exception that does not pickle: its text
            conn.send((rid, None, took, cpu, RuntimeError(f"{type(err or exc).__name__}: {err or exc}")))


class PlannerProcess:
    """A planner served by a forked child process (module docstring).

    ``submit(state, t, speed=None) -> rid`` sends one request (``speed``: a new ``planner.speed`` first,
    for the loop's speed ramp); ``result(rid) -> (plan, seconds)`` blocks until that request's plan is
    back (earlier results are kept until asked for or :meth:`discard`-ed); ``times`` holds every solve's
    wall time in request order once received, ``cpu_time`` their CPU seconds; :meth:`stats` the child planner's ``stats``; :meth:`close`.
    """

    def __init__(self, planner):
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(planner, child), daemon=True, name="stlc-planner")
        self._proc.start()
        child.close()
        self.rate_hz = planner.rate_hz
        self.times = []
        self.cpu_time = 0.0  # the child's CPU seconds in plan() so far
        self._sent = 0
        self._received = 0
        self._done = {}  # rid -> (plan, took, err), received and not yet asked for
        self._dropped = set()
        self._closer = weakref.finalize(self, PlannerProcess._shutdown, self._conn, self._proc)

    def submit(self, state, t: float, speed=None) -> int:
        rid = self._sent
        try:
            self._conn.send(("plan", rid, state, t, speed))
        except OSError as exc:  # the child is gone (a broken pipe)
            raise self._ended() from exc
        self._sent += 1
        return rid

    def _ended(self) -> RuntimeError:
        self._proc.join(timeout=1.0)
        return RuntimeError(f"the planner process ended (exit code {self._proc.exitcode})")

    def _receive_one(self):
        try:
            while not self._conn.poll(0.5):  # never wait forever on a child that died
                if not self._proc.is_alive():
                    raise EOFError
            rid, plan, took, cpu, err = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise self._ended() from exc
        self._received += 1
        self.times.append(took)
        self.cpu_time += cpu
        if rid in self._dropped:
            self._dropped.discard(rid)
        else:
            self._done[rid] = (plan, took, err)

    def result(self, rid: int):
        """``(plan, seconds)`` of request ``rid``; raises the planner's exception if it raised one."""
        while rid not in self._done:
            self._receive_one()
        plan, took, err = self._done.pop(rid)
        if err is not None:
            raise err
        return plan, took

    def discard(self, rid: int):
        """Request ``rid``'s plan will not be asked for (stale): its time is still recorded."""
        if self._done.pop(rid, None) is None:
            self._dropped.add(rid)

    def drain(self):
        """Wait for every outstanding request (so that ``times`` is complete)."""
        while self._received < self._sent:
            self._receive_one()

    def stats(self):
        self.drain()
        self._conn.send(("stats",))
        return self._conn.recv()

    def close(self):
        self._closer()

    @staticmethod
    def _shutdown(conn, proc):
        try:
            conn.send(("close",))
        except (OSError, ValueError):
            pass
        proc.join(timeout=2.0)
        if proc.is_alive():
            proc.terminate()
        conn.close()
