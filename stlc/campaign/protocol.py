"""The push-limit search of the campaign: bisection, then a confirmation scan (issue 15's protocol).

One search for every controller and model. It is written as a generator (:func:`limit_search`)
that yields the next force to try and is sent back the verdict ``(success, reason)``, so the same
code runs synchronously (:func:`run_search`, e.g. on a synthetic success function) and inside the
distributed engine, which keeps many cells' searches in flight and sends each verdict as its
simulation finishes. Forces are rounded to ``decimals`` (1e-3 N): a force is a record key.

1. Bisection on [0, f_max], assuming success is monotone in F: f_max first (a survived f_max is
   ``capped``), then ``iterations`` midpoints; ``lo`` is the last success (0 when none).
2. Confirmation: the candidate c (first ``lo``) and c (1 - x) for every x in ``confirm_below``
   (5 % and 10 %) must all recover (tried in that order, up to the first failure). If one fails, success was not monotone there: the first failure
   becomes the smallest force seen to fail, the next candidate the largest force seen to succeed
   below it (or 0.9 of it when there is none), and the scan repeats. Every round lowers the first
   failure (each scanned failure lies below the candidate), so the search ends: with a confirmed
   limit, or with 0 once the candidate drops below half the bisection's resolution f_max / 2^iterations.

The result: the confirmed limit (N; N s = N x duration), the first failure (the smallest force seen
to fail, inf when none), the bisection's own answer for comparison, and every trial.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass, field

__all__ = ["LimitResult", "expected_trials", "limit_search", "run_search"]


@dataclass
class LimitResult:
    confirmed: float            # largest force whose scan all recovered [N] (0: none)
    first_failure: float        # smallest force seen to fail [N] (inf: none)
    bisection: float            # the bisection's last success [N]
    capped: bool                # f_max itself recovered and was confirmed
    reason: str                 # why the first failure failed
    trials: dict = field(default_factory=dict)   # force -> (success, reason), in the order tried

    @property
    def simulations(self) -> int:
        return len(self.trials)


def expected_trials(iterations: int, confirm_below: Iterable[float]) -> int:
    """The trials of a search that confirms at once: f_max, the midpoints and the scan's new forces."""
    return 1 + iterations + len(tuple(confirm_below))


def _ask(seen: dict, force: float):
    if force not in seen:
        verdict = yield force
        seen[force] = (bool(verdict[0]), str(verdict[1]))
    return seen[force][0]


def limit_search(f_max: float, iterations: int, confirm_below=(0.05, 0.10),
                 decimals: int = 3) -> Generator[float, tuple, LimitResult]:
    """The search of the module docstring: ``force = next(gen)``, then ``gen.send((ok, reason))``
    until ``StopIteration``, whose ``value`` is the :class:`LimitResult`."""
    seen: dict = {}
    f_max = round(float(f_max), decimals)
    floor = 0.5 * f_max / 2 ** iterations
    lo, hi = 0.0, f_max
    capped_top = yield from _ask(seen, f_max)
    if capped_top:
        lo = f_max
    else:
        for _ in range(iterations):
            mid = round(0.5 * (lo + hi), decimals)
            if (yield from _ask(seen, mid)):
                lo = mid
            else:
                hi = mid
    bisection = lo
    cand = lo
    while cand >= floor:
        scan = [cand] + [round(cand * (1.0 - x), decimals) for x in confirm_below]
        for f in scan:
            if not (yield from _ask(seen, f)):
                break   # not confirmed: the rest of this scan would not change the next candidate
        else:
            break
        fails = [f for f, (ok, _) in seen.items() if not ok]
        first = min(fails)
        below = [f for f, (ok, _) in seen.items() if ok and f < first]
        cand = max(below) if below else round(0.9 * first, decimals)
    else:
        cand = 0.0
    fails = [f for f, (ok, _) in seen.items() if not ok]
    first = min(fails) if fails else math.inf
    return LimitResult(confirmed=cand, first_failure=first, bisection=bisection,
                       capped=cand == f_max, reason=seen[first][1] if fails else "", trials=seen)


def run_search(trial: Callable[[float], tuple], f_max: float, iterations: int, confirm_below=(0.05, 0.10),
               decimals: int = 3) -> LimitResult:
    """Drive :func:`limit_search` synchronously with ``trial(force) -> (success, reason)``."""
    gen = limit_search(f_max, iterations, confirm_below, decimals)
    try:
        force = next(gen)
        while True:
            force = gen.send(trial(force))
    except StopIteration as stop:
        return stop.value
