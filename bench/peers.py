"""Benchmark (issue 16): stlc vs sentil, mstlo-python, tidystl and rtamt, offline and online, in one run.

    /work/peers-venv/bin/python bench/peers.py                      # N = 1e3, 1e4, 1e5
    python bench/peers.py --sizes 1000 10000 --repeat 11 --hand-sizes 100000 1000000

The peers are a bench-only extra (``pip install -e .[peers]``, or a separate venv: they are not in the
lock); a peer that is not installed is skipped with a note. Signal: mstlo's published benchmark
generator (``benchmarks/synthetic_signal/signals.py`` of INTO-CPS-Association/mstlo-benchmarks),
re-implemented: 20,000 samples at 1 Hz of a linear chirp from 0.01 Hz to 0.0001 Hz ending one sample
past the last, tiled or cut to N; ``y`` (formula b only) is the same chirp 5,000 samples later, plus
0.5. dt = 1, so bounds are samples. Formulas: mstlo's f1-f4 and b (see ``FORMULAS``).

Offline, each tool computes the robustness at every sample: stlc through its compiled evaluator
(``doc.compiled(name, 1).evaluator()``, no per-call set-up; ``doc.robustness`` is that plus the look-up,
column "stlc api"), sentil ``Monitor(..., Config(TimeMode.Discrete)).robustness_signal`` on a prepared
``Trace``, mstlo ``Monitor.update_batch`` (its online engine fed the whole trace; a fresh monitor per
run), tidystl ``robustness`` on a prepared ``Signal``, rtamt ``StlDiscreteTimeSpecification.evaluate``.
"hand" is a hand-vectorised numpy/scipy evaluation of the same signal (``scipy.ndimage`` filters for
the windows; for until the doubling scan in a few lines of numpy). Online: one ``update`` per sample
(stlc, sentil, mstlo), and stlc's ``update_many`` over the whole trace; per sample = a run's time / N
(the monitor's construction and stlc's ``finish()`` included). Times are process CPU time over
interleaved rounds (:func:`interleaved`): on this shared machine, wall-clock blocks of one tool's runs
moved medians by up to 2x between runs.

Every value is compared with stlc's before timing; where a peer's semantics differ only the samples
where both are defined are compared, as printed per cell: mstlo's delayed monitor emits only samples
whose windows lie inside the trace (no end-of-trace clipping; and its until is non-strict, which gives
the same values on f3 because there ``g < f`` everywhere); tidystl is dense-time (piecewise-linear)
and is compared at the samples; sentil's online verdicts at sample j are for sample j - horizon.
stlc's online monitor refuses an unbounded ``always`` (E601), so online b is b's body,
``(x > 0) implies eventually[0, 50] (y < 1)``, for every tool. Ratios are peer median / stlc median.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import platform
import signal as unix_signal
import sys
import time
from functools import partial

import numpy as np
from machine import machine_line
from monitor import fmt_time, median_p95, run_rtamt, timed
from scipy import ndimage
from scipy.signal import chirp

import stlc

BODY_B = "(x > 0) implies eventually[0, 50] (y < 1)"
FORMULAS = {
    "f1": {"stlc": "(x < 0.5) and (x > -0.5)", "sentil": "(x < 0.5) && (x > -0.5)",
           "mstlo": "(x < 0.5) and (x > -0.5)", "tidystl": "(x < 0.5) and (x > -0.5)",
           "rtamt": "(x < 0.5) and (x > -0.5)"},
    "f2": {"stlc": "always[0, 1000] ((x > 0.5) implies eventually[0, 100] (x < 0))",
           "sentil": "G[0,1000](x > 0.5 -> F[0,100](x < 0))", "mstlo": "G[0,1000] (x > 0.5 -> F[0,100] (x < 0.0))",
           "tidystl": "G[0,1000](not (x > 0.5) or F[0,100](x < 0))",
           "rtamt": "always[0,1000]((x > 0.5) -> eventually[0,100](x < 0))"},
    "f3": {"stlc": "(x < 0.5) until[0, 1000] (x < 0)", "sentil": "(x < 0.5) U[0,1000] (x < 0)",
           "mstlo": "(x < 0.5) U[0,1000] (x < 0.0)", "tidystl": "(x < 0.5) U[0,1000] (x < 0)",
           "rtamt": "(x < 0.5) until[0,1000] (x < 0)"},
    "f4": {"stlc": "always[0, 100] (x < 0.5) or always[100, 150] (x > 0)",
           "sentil": "G[0,100](x < 0.5) || G[100,150](x > 0)", "mstlo": "(G[0,100] (x < 0.5)) or (G[100,150] (x > 0.0))",
           "tidystl": "G[0,100](x < 0.5) or G[100,150](x > 0)",
           "rtamt": "always[0,100](x < 0.5) or always[100,150](x > 0)"},
    # mstlo needs bounded windows (its delayed monitor would emit nothing for G before the end): no b
    "b": {"stlc": f"always ({BODY_B})", "sentil": "G(x > 0 -> F[0,50](y < 1))", "mstlo": None,
          "tidystl": "G[0,1000000000](not (x > 0) or F[0,50](y < 1))",
          "rtamt": "always((x > 0) -> eventually[0,50](y < 1))"},
}
ONLINE = {"stlc": BODY_B, "sentil": "x > 0 -> F[0,50](y < 1)", "mstlo": "x > 0.0 -> F[0,50] (y < 1.0)"}
HORIZON = {"f1": 0, "f2": 1100, "f3": 1000, "f4": 150, "b": 50}   # b: of the online body


def signals(n: int) -> dict[str, np.ndarray]:
    base_n = 20_000
    t = np.arange(base_n, dtype=float)
    base = chirp(t, f0=0.01, f1=0.0001, t1=float(base_n), method="linear")
    x = np.resize(base, n)                                 # tiled, or cut, to n samples
    return {"x": x, "y": np.resize(np.roll(base, 5_000), n) + 0.5}


# --------------------------------------------------------------------------- hand-vectorised


def window(v, lo, hi, kind):
    """min/max of ``v`` over ``[k+lo, k+hi]``, clipped at the end (identity beyond it)."""
    w, fill = hi - lo + 1, (np.inf if kind == "min" else -np.inf)
    f = ndimage.minimum_filter1d if kind == "min" else ndimage.maximum_filter1d
    out = f(v, w, mode="constant", cval=fill, origin=-(w // 2))
    if lo:
        out = np.concatenate([out[lo:], np.full(min(lo, v.size), fill)])
    return out


def until_window(f, g, length):
    """max over d in [0, length-1] of min(g[k+d], min f[k..k+d-1]): the clamp maps composed by doubling."""
    a, b, s, n = g.copy(), f.copy(), 1, f.size
    while s < min(length, n):
        a[:-s] = np.maximum(a[:-s], np.minimum(b[:-s], a[s:]))
        b[:-s] = np.minimum(b[:-s], b[s:])
        s *= 2
    return np.minimum(window(g, 0, length - 1, "max"), a)


HAND = {
    "f1": lambda x, y: np.minimum(0.5 - x, x + 0.5),
    "f2": lambda x, y: window(np.maximum(0.5 - x, window(-x, 0, 100, "max")), 0, 1000, "min"),
    "f3": lambda x, y: until_window(0.5 - x, -x, 1001),
    "f4": lambda x, y: np.maximum(window(0.5 - x, 0, 100, "min"), window(x, 100, 150, "min")),
    "b": lambda x, y: np.minimum.accumulate(np.maximum(-x, window(1.0 - y, 0, 50, "max"))[::-1])[::-1],
}


# --------------------------------------------------------------------------- the peers, offline


def offline_runners(name, sig, n):
    """``{peer: (run, compare)}``: ``run()`` gives the peer's signal; ``compare(theirs, ours)`` the
    samples both define, as ``(theirs, ours)`` arrays."""
    t = np.arange(n, dtype=float)
    text = FORMULAS[name]
    used = {k: v for k, v in sig.items() if k == "x" or name == "b"}
    whole = lambda theirs, ours: (np.asarray(theirs, dtype=float).ravel(), ours)
    out = {}
    try:
        import sentil

        mon = sentil.Monitor(sentil.Formula.parse(text["sentil"]), sentil.Config(sentil.TimeMode.Discrete))
        trace = sentil.Trace(t, used)
        out["sentil 0.3.1"] = (lambda mon=mon, trace=trace: mon.robustness_signal(trace), whole)
    except ImportError:
        pass
    try:
        import mstlo_python

        if text["mstlo"] is not None:
            parsed = mstlo_python.parse_formula(text["mstlo"])
            batch = {k: list(zip(v.tolist(), t.tolist())) for k, v in used.items()}

            def run_mstlo():
                m = mstlo_python.Monitor(parsed, semantics="DelayedQuantitative")
                return m.update_batch(batch).verdicts()

            def emitted(theirs, ours):
                k = np.array([s for s, _ in theirs], dtype=int)
                return np.array([v for _, v in theirs], dtype=float), ours[k]
            out["mstlo-python 0.2.2"] = (run_mstlo, emitted)
    except ImportError:
        pass
    try:
        import tidystl

        tree, signal = tidystl.parse(text["tidystl"]), tidystl.Signal.from_dict(t, used)
        out["tidystl 0.2.0"] = (lambda: tidystl.robustness(tree, signal), whole)
    except ImportError:
        pass
    try:
        import rtamt  # noqa: F401

        out["rtamt 0.4.10"] = (lambda: run_rtamt(text["rtamt"], sig["x"], sig["y"]), whole)
    except ImportError:
        pass
    return out


@contextlib.contextmanager
def deadline(seconds: float):
    """Raise ``TimeoutError`` in the block after ``seconds`` (a Python-level peer is interrupted)."""
    def expired(*_):
        raise TimeoutError
    previous = unix_signal.signal(unix_signal.SIGALRM, expired)
    unix_signal.setitimer(unix_signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        unix_signal.setitimer(unix_signal.ITIMER_REAL, 0)
        unix_signal.signal(unix_signal.SIGALRM, previous)


def agreement(theirs, ours):
    """``'all N'`` or ``'k of N'`` samples equal to 1e-9 (the count compared is what both define)."""
    if theirs.size == 0:
        return "none defined (no complete window)"
    same = np.isclose(theirs, ours, rtol=0, atol=1e-9) | (theirs == ours)
    return f"all {same.size}" if same.all() else f"{int(same.sum())} of {same.size}"


def offline_table(sizes, repeat, limit):
    print(f"\n### Offline: whole robustness signal, CPU time, median / p95 over {repeat} interleaved rounds "
          f"(a peer slower than 0.5 s a run: fewer runs, on its own)\n")
    print("| formula | N | stlc median | stlc p95 | stlc api | hand numpy/scipy | stlc / hand | peer | peer median "
          "| peer p95 | peer / stlc | samples equal |")
    print("|" + "---|" * 12)
    per_sample = {}
    for name, text in FORMULAS.items():
        doc = stlc.loads(f"signal x, y\nspec phi = {text['stlc']}\n", f"<{name}>")
        ev = doc.compiled("phi", 1.0).evaluator()
        for n in sizes:
            sig = signals(n)
            ours = ev(sig, check_horizon=False)
            assert np.array_equal(ours, doc.robustness("phi", sig, 1.0, check_horizon=False))
            hand = HAND[name](sig["x"], sig["y"])
            assert np.array_equal(ours, hand), f"hand {name} N={n}"
            fast = {"stlc": (partial(ev, sig, check_horizon=False),),
                    "api": (partial(doc.robustness, "phi", sig, 1.0, check_horizon=False),),
                    "hand": (partial(HAND[name], sig["x"], sig["y"]),)}
            rows, slow, equal, order = {}, {}, {}, []
            for peer, (run, compare) in offline_runners(name, sig, n).items():
                order.append(peer)
                key = (peer, name)
                if key in per_sample and per_sample[key] * n > limit:
                    rows[peer] = f"{peer} | skipped (projected {per_sample[key] * n:.0f} s) | — | — | —"
                    continue
                t0 = time.process_time()
                try:
                    with deadline(limit):
                        theirs = run()
                except TimeoutError:
                    per_sample[key] = np.inf
                    rows[peer] = None   # filled below, against stlc's median
                    continue
                first = time.process_time() - t0
                equal[peer] = agreement(*compare(theirs, ours))
                if first < 0.5:
                    fast[peer] = (run,)
                else:
                    slow[peer] = [first, *timed(run, max(0, min(repeat, int(2.0 / first)) - 1), time.process_time)]
            times = {**interleaved(fast, repeat), **slow}
            st, api, ht = (median_p95(times[k]) for k in ("stlc", "api", "hand"))
            for peer in order:
                if peer in times:
                    pt = median_p95(times[peer])
                    per_sample[(peer, name)] = pt[0] / n
                    rows[peer] = f"{peer} | {fmt_time(pt[0])} | {fmt_time(pt[1])} | {pt[0] / st[0]:.2f} | {equal[peer]}"
                elif rows[peer] is None:
                    rows[peer] = f"{peer} | > {limit:.0f} s (stopped) | — | > {limit / st[0]:.0f} | —"
            for i, row in enumerate([rows[p] for p in order] or ["— | — | — | — | —"]):
                head = (f"| {name} | {n:.0e} | {fmt_time(st[0])} | {fmt_time(st[1])} | {fmt_time(api[0])} "
                        f"| {fmt_time(ht[0])} | {st[0] / ht[0]:.2f} | ") if i == 0 else "| | | | | | | | "
                print(head + row + " |", flush=True)


def hand_table(sizes, repeat):
    print(f"\n### Offline at large N: stlc's evaluator vs the hand-vectorised evaluation, median over {repeat} runs\n")
    print("| formula | N | stlc median | stlc p95 | hand median | hand p95 | stlc / hand |")
    print("|" + "---|" * 7)
    for name, text in FORMULAS.items():
        ev = stlc.loads(f"signal x, y\nspec phi = {text['stlc']}\n").compiled("phi", 1.0).evaluator()
        for n in sizes:
            sig = signals(n)
            assert np.array_equal(ev(sig), HAND[name](sig["x"], sig["y"]))
            st = median_p95(timed(partial(ev, sig), repeat))
            ht = median_p95(timed(partial(HAND[name], sig["x"], sig["y"]), repeat))
            print(f"| {name} | {n:.0e} | {fmt_time(st[0])} | {fmt_time(st[1])} | {fmt_time(ht[0])} "
                  f"| {fmt_time(ht[1])} | {st[0] / ht[0]:.2f} |", flush=True)


def fixed_table(calls):
    """The call's cost above the bare array work at N = 1e3: the evaluator, the hand evaluation and
    the pre-issue-16 path (``check_signals`` + the memoised lowering walk), interleaved call by call;
    the minimum over ``calls`` (the least disturbed by other processes) and the median."""
    from stlc.monitor import robustness_signal

    print(f"\n### Fixed cost at N = 1e3: interleaved calls, minimum / median over {calls}\n")
    print("| formula | evaluator | hand | evaluator - hand (minima) | old path: check_signals + lowering walk |")
    print("|" + "---|" * 5)
    sig = signals(1_000)
    for name, text in FORMULAS.items():
        doc = stlc.loads(f"signal x, y\nspec phi = {text['stlc']}\n")
        ev, formula = doc.compiled("phi", 1.0).evaluator(), doc.discretised("phi", 1.0)

        def old(doc=doc, formula=formula):
            c = doc.check_signals("phi", sig, 1.0, False, batch=True)
            return robustness_signal(formula, c.arrays, 1.0, stlc.Standard(), doc.param_env(None, numeric=True),
                                     {}, doc.sources, n=c.n, batch=c.batch)[0]
        runs = [partial(ev, sig, check_horizon=False), partial(HAND[name], sig["x"], sig["y"]), old]
        assert np.array_equal(runs[0](), runs[2]())
        times = [[], [], []]
        for _ in range(calls):
            for run, out in zip(runs, times):
                t0 = time.perf_counter()
                run()
                out.append(time.perf_counter() - t0)
        (e, em), (h, hm), (o, om) = ((min(t) * 1e6, float(np.median(t)) * 1e6) for t in times)
        print(f"| {name} | {e:.0f} / {em:.0f} µs | {h:.0f} / {hm:.0f} µs | {e - h:.0f} µs | {o:.0f} / {om:.0f} µs |",
              flush=True)


# --------------------------------------------------------------------------- online


def online_runners(name, sig, n):
    """``{tool: (run, values)}``: ``run()`` streams the trace; ``values(out, ours)`` the compared pair."""
    text = FORMULAS[name]["stlc"] if name != "b" else ONLINE["stlc"]
    doc = stlc.loads(f"signal x, y\nspec phi = {text}\n")
    names = ["x", "y"] if name == "b" else ["x"]
    rows = [dict(zip(names, map(float, vals))) for vals in zip(*(sig[s] for s in names))]
    times = [float(j) for j in range(n)]
    out = {}

    def stlc_update(native=False):
        mon, got = doc.online("phi", 1.0, native=native), []
        update = mon.update
        for t, row in zip(times, rows):
            got += update(t, row)
        return got + mon.finish()

    def stlc_many():
        mon = doc.online("phi", 1.0)
        return mon.update_many(np.arange(n, dtype=float), {s: sig[s] for s in names}) + mon.finish()

    every = lambda got, ours: (np.array([v for _, v in got]), ours)
    out["stlc update"] = (stlc_update, every)
    doc.online("phi", 1.0, native=True)     # compiled once (cached): the runs time the monitor, not gcc
    out["stlc update, native"] = (lambda: stlc_update(native=True), every)
    if hasattr(doc.online("phi", 1.0), "update_many"):
        out["stlc update_many"] = (stlc_many, every)
    lag = HORIZON[name]
    try:
        import sentil

        sentil_formula = sentil.Formula.parse(FORMULAS[name]["sentil"] if name != "b" else ONLINE["sentil"])

        def run_sentil():
            mon = sentil.OnlineMonitor(sentil_formula)
            update = mon.update
            return [update(t, row) for t, row in zip(times, rows)]

        def resolved(got, ours):   # the verdict at sample j is for sample j - horizon
            j = np.array([i for i, r in enumerate(got) if r.resolved and i >= lag], dtype=int)
            return np.array([got[i].value for i in j]), ours[j - lag]
        out["sentil 0.3.1"] = (run_sentil, resolved)
    except ImportError:
        pass
    try:
        import mstlo_python

        mstlo_formula = mstlo_python.parse_formula(FORMULAS[name]["mstlo"] if name != "b" else ONLINE["mstlo"])

        def run_mstlo():
            mon, got = mstlo_python.Monitor(mstlo_formula, semantics="DelayedQuantitative"), []
            update = mon.update
            for t, row in zip(times, rows):
                for s, v in row.items():
                    got += update(s, v, t).verdicts()
            return got

        def emitted(got, ours):
            k = np.array([s for s, _ in got], dtype=int)
            return np.array([v for _, v in got], dtype=float), ours[k]
        out["mstlo-python 0.2.2"] = (run_mstlo, emitted)
    except ImportError:
        pass
    offline = doc.robustness("phi", sig, 1.0, check_horizon=False)
    return out, offline


def interleaved(runners, rounds):
    """``{tool: [CPU seconds per run]}``: ``rounds`` rounds, each tool once a round in a rotated order.
    A round starts with a collection; each timed run follows an untimed one of the same tool (warm
    caches, as in a loop of calls: a run right after another tool's, or after the collection's walk of
    the heap, measured 2-5x slower at N = 1e3) and runs with the collector off (no tool pays for
    another's garbage). Process CPU time: what this shared machine gives to other processes is not
    counted (every peer here runs on one thread: its CPU time is its wall time, alone)."""
    tools = list(runners)
    times = {tool: [] for tool in tools}
    for r in range(rounds):
        gc.collect()
        for tool in tools[r % len(tools):] + tools[:r % len(tools)]:
            run = runners[tool][0]
            run()
            gc.disable()
            try:
                t = time.process_time()
                run()
                times[tool].append(time.process_time() - t)
            finally:
                gc.enable()
    return times


def online_table(sizes, repeat):
    print(f"\n### Online: CPU time per sample of a whole run (monitor built, every sample fed, finished), "
          f"median / p95 over interleaved rounds ({repeat} at N = 1e5, more at smaller N)\n")
    print("| formula | N | tool | per sample median | p95 | tool / stlc update | tool / stlc native | samples equal |")
    print("|" + "---|" * 8)
    for name in FORMULAS:
        for n in sizes:
            sig = signals(n)
            runners, offline = online_runners(name, sig, n)
            equal = {tool: agreement(*values(run(), offline)) for tool, (run, values) in runners.items()}
            rounds = max(repeat, int(repeat * 100_000 / n) // 4)   # ~ the same total time at every N
            times = interleaved(runners, rounds)
            base = median_p95(times["stlc update"])[0]
            native = median_p95(times["stlc update, native"])[0]
            label = f"{name} (body)" if name == "b" else name
            for tool in runners:
                med, p95 = (t / n for t in median_p95(times[tool]))
                print(f"| {label} | {n:.0e} | {tool} | {med * 1e6:.2f} µs | {p95 * 1e6:.2f} µs | {med * n / base:.2f} "
                      f"| {med * n / native:.2f} | {equal[tool]} |", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[1_000, 10_000, 100_000])
    parser.add_argument("--hand-sizes", type=int, nargs="*", default=[100_000, 1_000_000])
    parser.add_argument("--repeat", type=int, default=21)
    parser.add_argument("--online-repeat", type=int, default=7, help="rounds at N = 1e5 (more at smaller N)")
    parser.add_argument("--limit", type=float, default=20.0, help="skip a peer above this projected time per run (s)")
    parser.add_argument("--skip-online", action="store_true")
    parser.add_argument("--online-only", action="store_true", help="only the online table")
    parser.add_argument("--fixed-calls", type=int, default=3000, help="calls per formula of the fixed-cost table (0: none)")
    args = parser.parse_args(argv)
    versions = []
    for module in ("sentil", "mstlo_python", "tidystl", "rtamt"):
        try:
            __import__(module)
            versions.append(module)
        except ImportError:
            versions.append(f"{module} (not installed: skipped)")
    print(f"{machine_line()}; python {platform.python_version()}, numpy {np.__version__}, stlc {stlc.__version__}; "
          f"peers: {', '.join(versions)}; dt = 1, mstlo's chirp")
    if not args.online_only:
        offline_table(args.sizes, args.repeat, args.limit)
        if args.fixed_calls:
            fixed_table(args.fixed_calls)
        if args.hand_sizes:
            hand_table(args.hand_sizes, max(3, args.repeat // 3))
    if not args.skip_online:
        online_table(args.sizes, args.online_repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
