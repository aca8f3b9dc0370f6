"""Benchmark (issue 16): interval robustness (RoSI) of the pending samples, asked for after every sample.

    /work/peers-venv/bin/python bench/online_rosi.py --steps 300

``update`` + ``pending()`` per sample on an ``intervals=True`` monitor (stlc.online.pending), beside
the same on a twin monitor with ``pending()`` as it was before (``stlc.online.intervals.pending_intervals``,
the interval lowering of the whole record per call; both lists checked equal at every sample), and
mstlo-python's ``Rosi`` monitor (where installed), whose every update returns the intervals of its
pending samples, compared interval by interval with stlc's. Signal and formulas: bench/peers.py's
(mstlo's chirp, dt = 1; f1 has nothing pending, b online is its body). Per-sample wall times,
median / p95, in one run, interleaved sample by sample.
"""

from __future__ import annotations

import argparse
import contextlib
import platform
import sys
import time

import numpy as np
from machine import machine_line
from monitor import fmt_time, median_p95
from peers import FORMULAS, ONLINE, signals

import stlc


def rosi_table(steps):
    """Interval robustness of the pending samples, asked for after every sample: ``update`` +
    ``pending()`` per sample (the old on-demand lowering, :func:`stlc.online.intervals.pending_intervals`,
    beside it on a twin monitor, call by call), and mstlo's ``Rosi`` monitor, whose every update
    returns the pending intervals; timed after ``latency + 100`` samples, when every record is full
    (``latency + 1`` samples for these formulas: no past operator above a delay)."""
    from stlc.online.intervals import pending_intervals

    print(f"\n### Pending intervals (RoSI) after every sample: update + pending(), median / p95 over {steps} samples\n")
    print("| formula | latency | stlc now | stlc before | before / now | mstlo Rosi | mstlo / stlc now "
          "| intervals equal to mstlo's |")
    print("|" + "---|" * 8)
    for name in ("f2", "f3", "f4", "b"):
        text = FORMULAS[name]["stlc"] if name != "b" else ONLINE["stlc"]
        doc = stlc.loads(f"signal x, y\nspec phi = {text}\n")
        new, old = doc.online("phi", 1.0, intervals=True), doc.online("phi", 1.0, intervals=True)
        warm = new.latency + 100
        sig, names = signals(warm + steps), (["x", "y"] if name == "b" else ["x"])
        rows = [dict(zip(names, map(float, vals))) for vals in zip(*(sig[s] for s in names))]

        def old_pending(mon=old):   # pending() as it was: the interval lowering of the whole record per call
            return [(mon.time_of(k), lo, hi) for k, lo, hi in
                    pending_intervals(mon.formula, mon._leaves, mon._record, mon.samples, mon.latency)]
        mstlo = None
        with contextlib.suppress(ImportError):
            import mstlo_python

            mstlo = mstlo_python.Monitor(mstlo_python.parse_formula(FORMULAS[name]["mstlo"] if name != "b"
                                                                    else ONLINE["mstlo"]), semantics="Rosi")
        times, equal, compared = ([], [], []), 0, 0
        for j, row in enumerate(rows):
            timing = j >= warm
            t0 = time.perf_counter()
            new.update(float(j), row)
            got = new.pending()
            t1 = time.perf_counter()
            old.update(float(j), row)
            want = old_pending() if timing else None
            t2 = time.perf_counter()
            theirs = None
            if mstlo is not None:
                for s, v in row.items():
                    out = mstlo.update(s, v, float(j))
                theirs = dict(out.verdicts()) if timing else None
            t3 = time.perf_counter()
            if timing:
                assert got == want, (name, j)
                for out, t in zip(times, (t1 - t0, t2 - t1, t3 - t2)):
                    out.append(t)
                for t, lo, hi in got if theirs is not None else ():
                    compared += 1
                    equal += theirs.get(t) == (lo, hi)
        (n, _), (o, _), (m, m95) = (median_p95(t) for t in times)
        n95, o95 = median_p95(times[0])[1], median_p95(times[1])[1]
        peer = f"{fmt_time(m)} / {fmt_time(m95)} | {m / n:.2f} | {equal} / {compared}" if mstlo else "- | - | -"
        print(f"| {name if name != 'b' else 'b (body)'} | {new.latency} | {fmt_time(n)} / {fmt_time(n95)} "
              f"| {fmt_time(o)} / {fmt_time(o95)} | {o / n:.1f} | {peer} |", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="timed samples per formula")
    args = parser.parse_args(argv)
    print(f"{machine_line()}; python {platform.python_version()}, numpy {np.__version__}, stlc {stlc.__version__}")
    rosi_table(args.steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
