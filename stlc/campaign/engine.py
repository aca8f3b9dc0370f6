"""The campaign engine: every cell's push-limit search, in parallel, on Dask distributed.

Why Dask distributed and not Ray: the work is many independent CPU-bound simulations of 0.1-30 s
that each return a small dict, and each search decides its next force from the last verdict. Dask's
futures API fits that exactly: ``as_completed`` accepts new futures while it is being iterated, so a
cell's next simulation is submitted the moment its previous one finishes (:func:`run_campaign`), and
``priority=`` puts the slow STL-MPC trials first and, among equals, the cells in the order given. ``LocalCluster`` starts worker processes on this
machine with one call, and ``Client(address)`` drives a running cluster of many machines (``dask
scheduler`` / ``dask worker``, or dask-jobqueue, dask-kubernetes) with the same code. It is a pure-Python
wheel (msgpack, tornado, psutil), starts in about a second per worker, and its workers keep module
state between tasks (each builds its controllers once). Ray's strengths -- actors, a shared-memory
object store for large arrays, GPU scheduling -- are not needed here, and it costs a large native
wheel with its own daemons (GCS, raylet), a slower start and a narrower set of Python versions.

The search itself is sequential per cell (bisection, then confirmation: :mod:`stlc.campaign.protocol`),
so the parallelism is across cells: all cells' searches are in flight at once, each with at most one
simulation running. Every finished simulation is stored at once (:mod:`stlc.campaign.store`); before
submitting a force the engine looks for its record, so a rerun simulates only what is missing and an
interrupted run resumes where it stopped. Records are written by this (the client) process, so the
workers of a remote cluster need no shared file system, only ``stlc`` installed.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

from .protocol import LimitResult, expected_trials, limit_search
from .settings import series_hash
from .store import RecordStore, record_key
from .trials import run_trial

__all__ = ["CampaignResult", "Cell", "TrialFailed", "open_client", "run_campaign"]


class TrialFailed(RuntimeError):
    """A simulation raised (not a fall: a bug, or a worker lost); the records so far are kept."""


@dataclass(frozen=True)
class Cell:
    series: str
    direction: float
    phase: float


@dataclass
class CampaignResult:
    limits: dict                        # Cell -> LimitResult
    simulated: int                      # simulations run now
    reused: int                         # records found on disk
    wall_s: float
    records: list = field(default_factory=list)   # every record of these cells (run now or reused)


def open_client(scheduler: str | None = None, workers: int = 2):
    """(client, cluster): a ``Client`` of the running scheduler at ``scheduler``, or of a new
    ``LocalCluster`` of ``workers`` single-threaded processes (one: a worker thread in this process;
    ``cluster`` is None for a remote one)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="20s"), None
    # one worker: a thread of this process (no process start-up; the simulations still leave this
    # thread, and the controller cache is this process's); more: one process per worker
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=workers > 1, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _warm(view: dict, digests: dict, cells) -> None:
    """Build the STL-MPC once here so that its compiled NLP is in the disk cache before the local
    workers start building theirs (else both compile the same C file at once)."""
    names = {c.series for c in cells if view["series"][c.series]["controller"] == "stl-mpc"}
    for name in sorted(names):
        if view["model"] == "reduced":
            from .trials import reduced_controller

            reduced_controller(view, name, digests[name])
        else:
            from .cassie import cassie_planner

            cassie_planner(view, name, digests[name])


def run_campaign(view: dict, cells, out, *, client=None, scheduler: str | None = None, workers: int = 2,
                 progress: bool = True, simulate: bool = True) -> CampaignResult:
    """Find the confirmed push limit of every cell (module docstring); ``view`` is a model's settings
    (:func:`stlc.campaign.settings.model_settings`), ``out`` the campaign directory. ``simulate=False``:
    only from the records (a cell whose search needs a missing record is left out of ``limits``)."""
    from dask.distributed import as_completed

    t0 = time.perf_counter()
    store = RecordStore(out)
    proto = view["protocol"]
    cells = list(dict.fromkeys(cells))
    digests = {c.series: series_hash(view, c.series) for c in cells}
    order = {c: i for i, c in enumerate(cells)}
    per_cell = expected_trials(proto["iterations"], proto["confirm_below"])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=per_cell * len(cells), desc=f"{view['model']} campaign", unit="sim", smoothing=0.05)
    searches = {c: limit_search(proto["f_max"], proto["iterations"], proto["confirm_below"]) for c in cells}
    limits: dict = {}
    pending: dict = {}
    keys: dict = {c: [] for c in cells}
    counts = {"simulated": 0, "reused": 0}
    own_client = client is None
    todo = None
    state = {"client": client, "cluster": None}

    def connect():
        """The client and the as_completed queue, on the first simulation to run (a rerun that finds
        every record starts no cluster)."""
        nonlocal todo
        if state["client"] is None:
            if scheduler is None:
                _warm(view, digests, cells)
            state["client"], state["cluster"] = open_client(scheduler, workers)
        if todo is None:
            todo = as_completed([], loop=state["client"].loop)
        return state["client"]

    def key_of(cell, force):
        return record_key(view["model"], cell.series, cell.direction, cell.phase, force, digests[cell.series])

    def advance(cell, verdict=None):
        """Send a verdict to the cell's search; answer its next forces from the store while it can;
        submit the first missing one (or record the cell's result)."""
        gen = searches[cell]
        try:
            force = next(gen) if verdict is None else gen.send(verdict)
            while True:
                key = key_of(cell, force)
                keys[cell].append(key)
                rec = store.get(key)
                if rec is None:
                    if not simulate:
                        return
                    break
                counts["reused"] += 1
                if bar is not None:
                    bar.update(1)
                force = gen.send((rec["success"], rec["reason"]))
        except StopIteration as stop:
            limits[cell] = stop.value
            if bar is not None:
                bar.total += stop.value.simulations - per_cell
                bar.refresh()
            return
        # the slow STL-MPC trials first; among equals the cells in the order given, so that cells
        # finish one after another (an interrupted run leaves complete cells) rather than all at the end
        mpc = view["series"][cell.series]["controller"] == "stl-mpc"
        fut = connect().submit(run_trial, view, digests[cell.series], cell.series, cell.direction, cell.phase, force,
                               key=f"trial-{key}", priority=(len(cells) if mpc else 0) + len(cells) - order[cell],
                               pure=False)
        pending[fut] = (cell, key)
        todo.add(fut)

    try:
        for c in cells:
            advance(c)
        for fut in todo or ():
            cell, key = pending.pop(fut)
            try:
                rec = fut.result()
            except Exception as exc:
                raise TrialFailed(f"the {cell.series} trial at {cell.direction:g} deg, phase {cell.phase:g}, "
                                  f"{key.split('__f')[1].split('__')[0]} N failed: {type(exc).__name__}: {exc}") from exc
            store.put(key, rec)
            counts["simulated"] += 1
            if bar is not None:
                bar.update(1)
            advance(cell, (rec["success"], rec["reason"]))
    finally:
        for fut in list(pending):
            fut.cancel()
        if bar is not None:
            bar.close()
        if own_client and state["client"] is not None:
            state["client"].close()
        if state["cluster"] is not None:
            state["cluster"].close()
    records = [r for c in cells for k in dict.fromkeys(keys[c]) if (r := store.get(k)) is not None]
    return CampaignResult(limits, counts["simulated"], counts["reused"], time.perf_counter() - t0, records)


def limit_row(cell: Cell, lim: LimitResult, view: dict) -> dict:
    """One CSV row of a cell (the columns of :data:`stlc.campaign.report.FIELDS`)."""
    dur = view["protocol"]["push_duration"]
    return {"controller": cell.series, "direction_deg": cell.direction, "phase": cell.phase,
            "confirmed_N": lim.confirmed, "confirmed_Ns": _impulse(lim.confirmed, dur),
            "first_failure_N": lim.first_failure, "first_failure_Ns": _impulse(lim.first_failure, dur),
            "bisection_N": lim.bisection, "capped": lim.capped, "simulations": lim.simulations,
            "reason_first_failure": lim.reason}


def _impulse(force, duration):
    """The push's impulse in N s, rounded to the bisection's resolution (no 22.031200000000002)."""
    return force if force is None else round(force * duration, 6)
