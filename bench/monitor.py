"""Benchmark: the stlc numpy monitor vs rtamt vs a hand-written vectorised numpy evaluation.

    python bench/monitor.py                 # N = 1e3, 1e4, 1e5; prints a markdown table
    python bench/monitor.py --repeat 15 --sizes 1000 10000
    python bench/monitor.py --smooth-only      # only the smooth-until table (scan vs the old loop)

For each formula and N, the full robustness signal (every sample) is computed by

* ``stlc``: ``Document.robustness(name, signals, dt)``, the public API (parse and discretise are done
  once, outside the timing, as a user would load a spec once and monitor many traces);
* ``stlc core``: the compiled evaluator ``doc.compiled(name, dt).evaluator()`` called directly (what
  ``Document.robustness`` runs after looking it up: the planned steps, the cheap signal checks);
* ``rtamt``: ``StlDiscreteTimeSpecification.evaluate`` (offline, discrete time), with the bounds written
  in samples and integer time stamps (period 1), which is the same semantics (checked below);
* ``numpy``: a hand-written vectorised evaluation of the same formula (an independent van Herk /
  Gil-Werman sliding min/max on a padded reshape for the windows; for ``until`` a loop over the offsets
  d = a..b of whole-array ``minimum``/``maximum``, O(n * b) but vectorised);
* ``swv``: for reference, ``numpy.lib.stride_tricks.sliding_window_view(...).min(axis=1)`` windows
  (the obvious vectorised O(n * w) way).

A second table times the smooth semantics (``LogSumExp(10)``) of ``until``: the Moebius-map scan of
:mod:`stlc.smooth_until` that the monitor uses ("scan") against the sequential loop it replaced,
``NumpyOps.recurrence`` ("loop", patched in for the run), on the bounded ``until`` formula (an
unbounded scan plus windows) and on the unbounded ``(x > -1) until (y > 1)``; rtamt has no smooth
semantics. Both are checked equal (to 1e-9) first.

All results are checked equal (to 1e-12) before timing. rtamt is skipped for an N where its projected
time (linear from the previous N) exceeds 60 s. Timings: median and p95 over ``--repeat`` runs
(rtamt: ``--rtamt-repeat``); ratios are of medians.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import sys
import time

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

import stlc
from stlc.monitor import NumpyOps

from machine import machine_line

DT = 0.01

FORMULAS = {
    # always[0, 5] ((x > 0) implies eventually[0, 0.5] (y < 1)): windows of 501 and 51 samples
    "response": {
        "stlc": "always[0, 5] ((x > 0) implies eventually[0, 0.5] (y < 1))",
        "rtamt": "always[0,500]((x > 0) -> eventually[0,50](y < 1))",
    },
    # (x > -1) until[0.1, 0.5] (y > 1): f must hold from now until g, which comes 10..50 samples later
    "until": {
        "stlc": "(x > -1) until[0.1, 0.5] (y > 1)",
        "rtamt": "(x > -1) until[10,50] (y > 1)",
    },
}


# --------------------------------------------------------------------------- hand-written numpy


def window_future(x: np.ndarray, lo: int, hi: int, ufunc, identity: float) -> np.ndarray:
    """``ufunc`` over x[k+lo .. k+hi] clipped to the trace (van Herk / Gil-Werman, written afresh)."""
    n = x.shape[0]
    w = hi - lo + 1
    shifted = np.full(n, identity)
    if lo < n:
        shifted[: n - lo] = x[lo:]
    blocks = -(-n // w) + 1
    padded = np.full(blocks * w, identity)
    padded[:n] = shifted
    grid = padded.reshape(blocks, w)
    prefix = ufunc.accumulate(grid, axis=1).ravel()
    suffix = ufunc.accumulate(grid[:, ::-1], axis=1)[:, ::-1].ravel()
    return ufunc(suffix[:n], prefix[w - 1: w - 1 + n])


def window_swv(x: np.ndarray, lo: int, hi: int, ufunc, identity: float) -> np.ndarray:
    n = x.shape[0]
    padded = np.concatenate([x[lo:], np.full(hi + 1, identity)])[: n + hi - lo]
    view = sliding_window_view(padded, hi - lo + 1)
    return (view.min(axis=1) if ufunc is np.minimum else view.max(axis=1))[:n]


def hand_response(x, y, window=window_future):
    # rho = min over [k, k+500] of max(-x, max over [k', k'+50] of (1 - y))
    inner = np.maximum(-x, window(1.0 - y, 0, 50, np.maximum, -np.inf))
    return window(inner, 0, 500, np.minimum, np.inf)


def hand_until(x, y, window=None):
    # max over d in [10, 50] of min(g[k+d], min f[k .. k+d-1]), with f = x + 1, g = y - 1
    f, g = x + 1.0, y - 1.0
    n = x.shape[0]
    held = np.full(n, np.inf)         # min f over [k, k+d-1]
    out = np.full(n, -np.inf)
    for d in range(0, 51):
        if d >= 1:
            fd = np.full(n, -np.inf)  # f beyond the trace never matters: g is -inf there too
            fd[: n - d + 1] = f[d - 1:]
            np.minimum(held, fd, out=held)
        if d >= 10:
            gd = np.full(n, -np.inf)
            gd[: n - d] = g[d:]
            np.maximum(out, np.minimum(gd, held), out=out)
    return out


HAND = {"response": hand_response, "until": hand_until}


# --------------------------------------------------------------------------- runners


def run_rtamt(text, x, y):
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = text
    spec.parse()
    n = x.shape[0]
    out = spec.evaluate({"time": list(range(n)), "x": x.tolist(), "y": y.tolist()})
    return np.array([v for _, v in out], dtype=float)


def timed(fn, repeat, clock=time.perf_counter):
    """``repeat`` times of ``fn()`` in a row on ``clock`` (wall time; ``time.process_time``: CPU time)."""
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append(clock() - t)
    return times


def median_p95(times):
    s = sorted(times)
    p95 = s[min(len(s) - 1, math.ceil(0.95 * len(s)) - 1)]
    return statistics.median(s), p95


def fmt_time(t):
    if t is None:
        return "—"
    if t < 1e-3:
        return f"{t * 1e6:.0f} µs"
    if t < 1:
        return f"{t * 1e3:.2f} ms"
    return f"{t:.2f} s"


SMOOTH = {
    "until": "(x > -1) until[0.1, 0.5] (y > 1)",
    "until unbounded": "(x > -1) until (y > 1)",
}


def smooth_table(sizes, repeat, loop_repeat):
    """Smooth until: the vectorised Moebius products vs the loops they replace (``NumpyOps.recurrence``
    for the unbounded until; the recurrence cut after the window's length for the bounded one)."""
    sem = stlc.LogSumExp(10.0)
    print(f"\nsmooth until, {sem}: median / p95 over {repeat} runs (loop {loop_repeat})\n")
    header = "| formula | N | scan median | scan p95 | loop median | loop p95 | loop / scan |"
    print(header)
    print("|" + "|".join(["---"] * (header.count("|") - 1)) + "|")
    from stlc.lowering import ArrayOps

    scan, window = NumpyOps.moebius_scan, NumpyOps.moebius_window

    def loop(self, f, g, semantics, future):
        return self.recurrence(f, g, semantics, future)

    for name, text in SMOOTH.items():
        doc = stlc.loads(f"signal x, y\nspec phi = {text}\n", f"<smooth {name}>")
        for n in sizes:
            rng = np.random.default_rng(n)
            signals = {"x": rng.normal(size=n), "y": rng.normal(size=n)}

            def run():
                return doc.robustness("phi", signals, DT, semantics=sem, check_horizon=False)

            fast = run()
            fast_t = median_p95(timed(run, repeat))
            # the reference: the sequential recurrence (unbounded) and the recurrence cut after the
            # window's length (bounded; ArrayOps' generic fallback)
            NumpyOps.moebius_scan, NumpyOps.moebius_window = loop, ArrayOps.moebius_window
            try:
                slow = run()
                slow_t = median_p95(timed(run, loop_repeat))
            finally:
                NumpyOps.moebius_scan, NumpyOps.moebius_window = scan, window
            finite = np.isfinite(slow)
            assert np.array_equal(np.isinf(fast), np.isinf(slow)) and np.array_equal(fast[~finite], slow[~finite])
            assert np.allclose(fast[finite], slow[finite], rtol=1e-9, atol=1e-9), name
            print(f"| {name} | {n:.0e} | {fmt_time(fast_t[0])} | {fmt_time(fast_t[1])} | {fmt_time(slow_t[0])} "
                  f"| {fmt_time(slow_t[1])} | {slow_t[0] / fast_t[0]:.1f}x |", flush=True)
    print("\nsmooth formulas: " + "; ".join(f"{k}: `{v}`" for k, v in SMOOTH.items()))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1_000, 10_000, 100_000])
    parser.add_argument("--repeat", type=int, default=11)
    parser.add_argument("--rtamt-repeat", type=int, default=3)
    parser.add_argument("--rtamt-limit", type=float, default=60.0, help="skip rtamt above this projected time (s)")
    parser.add_argument("--formulas", nargs="+", default=list(FORMULAS))
    parser.add_argument("--loop-repeat", type=int, default=5, help="runs of the smooth until's old loop")
    parser.add_argument("--smooth-only", action="store_true", help="only the smooth-until table")
    args = parser.parse_args(argv)
    if args.smooth_only:
        print(f"{machine_line()}; python {platform.python_version()}, numpy {np.__version__}, "
              f"stlc {stlc.__version__}, dt = {DT} s")
        smooth_table(args.sizes, args.repeat, args.loop_repeat)
        return 0

    try:
        import rtamt  # noqa: F401

        have_rtamt = True
    except ImportError:
        have_rtamt = False

    print(f"{machine_line()}; python {platform.python_version()}, numpy {np.__version__}, "
          f"stlc {stlc.__version__}, dt = {DT} s; median / p95 over {args.repeat} runs "
          f"(rtamt {args.rtamt_repeat})\n")
    header = ("| formula | N | stlc median | stlc p95 | stlc core median | hand numpy median | swv median "
              "| rtamt median | rtamt p95 | rtamt / stlc | stlc / hand | stlc core / hand |")
    print(header)
    print("|" + "|".join(["---"] * (header.count("|") - 1)) + "|")
    notes = []
    for name in args.formulas:
        spec = FORMULAS[name]
        doc = stlc.loads(f"signal x, y\nspec phi = {spec['stlc']}\n", f"<{name}>")
        hand = HAND[name]
        rtamt_per_sample = None
        for n in args.sizes:
            rng = np.random.default_rng(n)
            x, y = rng.normal(size=n), rng.normal(size=n)
            signals = {"x": x, "y": y}
            ref = doc.robustness("phi", signals, DT, check_horizon=False)
            mine = hand(x, y)
            assert np.allclose(ref, mine, rtol=0, atol=1e-12, equal_nan=False) or np.array_equal(ref, mine), name
            swv_t = None
            if name == "response":
                assert np.array_equal(hand(x, y, window_swv), mine)
                swv_t = median_p95(timed(lambda: hand(x, y, window_swv), max(3, args.repeat // 3)))[0]
            stlc_t = median_p95(timed(lambda: doc.robustness("phi", signals, DT, check_horizon=False), args.repeat))
            hand_t = median_p95(timed(lambda: hand(x, y), args.repeat))
            ev = doc.compiled("phi", DT).evaluator()
            assert np.array_equal(ev(signals, check_horizon=False), ref)
            core_t = median_p95(timed(lambda: ev(signals, check_horizon=False), args.repeat))
            rt = None
            if have_rtamt:
                projected = None if rtamt_per_sample is None else rtamt_per_sample * n
                if projected is not None and projected > args.rtamt_limit:
                    notes.append(f"rtamt skipped for {name} at N = {n}: projected {projected:.0f} s > "
                                 f"{args.rtamt_limit:.0f} s")
                else:
                    t0 = time.perf_counter()
                    theirs = run_rtamt(spec["rtamt"], x, y)
                    first = time.perf_counter() - t0
                    assert np.allclose(theirs, ref, rtol=0, atol=1e-12), f"rtamt disagrees on {name} at N = {n}"
                    more = timed(lambda: run_rtamt(spec["rtamt"], x, y), max(0, args.rtamt_repeat - 1))
                    rt = median_p95([first, *more])
                    rtamt_per_sample = rt[0] / n
            ratio_rt = f"{rt[0] / stlc_t[0]:.0f}x" if rt else "—"
            ratio_hand = f"{stlc_t[0] / hand_t[0]:.2f}"
            ratio_core = f"{core_t[0] / hand_t[0]:.2f}"
            print(f"| {name} | {n:.0e} | {fmt_time(stlc_t[0])} | {fmt_time(stlc_t[1])} | {fmt_time(core_t[0])} "
                  f"| {fmt_time(hand_t[0])} | {fmt_time(swv_t)} | {fmt_time(rt[0] if rt else None)} "
                  f"| {fmt_time(rt[1] if rt else None)} | {ratio_rt} | {ratio_hand} | {ratio_core} |", flush=True)
    if not have_rtamt:
        notes.append("rtamt is not installed: its columns are empty (pip install rtamt)")
    print()
    print("formulas: " + "; ".join(f"{k}: `{v['stlc']}`" for k, v in FORMULAS.items() if k in args.formulas))
    print("targets: rtamt / stlc >= 100 at N = 1e4; stlc / hand <= 3")
    for note in notes:
        print(f"note: {note}")
    smooth_table(args.sizes, args.repeat, args.loop_repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
