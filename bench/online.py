"""Per-sample cost of the online monitor, against rtamt's Python online monitor and sentil, side by side.

    python bench/online.py            # full run (a few minutes at most: rtamt is slow)
    python bench/online.py --quick    # fewer samples
    /work/peers-venv-online/bin/python bench/online.py --peers-only   # the sentil table alone

Second table (issue 16): mstlo's published formulas f1-f4 and b at dt = 1 on a 20,000-sample chirp,
stlc's ``update``/``step``/``update_many`` (blocks of 100 and 1000 samples, per sample) against sentil
0.3.1's ``OnlineMonitor.update(t, dict)`` (Rust, PyO3) when sentil is importable in the running venv
(install it beside the project, never into the dev venv: ``pip install sentil==0.3.1``), skipped with a
note otherwise. Like with like: both calls take the time and a dict of the formula's signals and return
one result per sample (stlc a ``[(t_k, value)]`` list, sentil a ``Robustness`` object with value and
bounds); the cheapest call of each is also timed (stlc's ``step(dict)`` -> float, sentil's
``update_packed(t, [values])``). Values are compared first: sentil's resolved value of sample ``k`` with stlc's; for ``b``
(an unbounded ``always``, rejected online by stlc with E601) stlc streams the body and sentil's upper
bound is compared with the running minimum of stlc's final body values.

For each formula both monitors are fed the same synthetic trace one sample at a time, as a control loop
would: stlc with ``OnlineMonitor.update(t, {signal: value})``, rtamt with
``StlDiscreteTimeSpecification.update(k, [(signal, value), ...])`` after ``pastify()`` (rtamt's online
mode for bounded-future formulas; its period is 1 s so the bounds are written in samples, the same
work). ``step(values)`` is stlc's variant without time stamps, returning the bare value (no list);
``realtime=True`` is the de-amortised monitor (worst-case O(1) per update, stlc.online.realtime).
Reported: mean cost per sample over the whole stream (one timer around the loop), median and
p95 of the individual updates after the warm-up (a timer around each call, so they include ~0.1 us of
timer overhead), and rtamt's mean over the stlc mean. Means are CPU time (``time.process_time``) so a
busy machine does not inflate them; ``--wall`` uses wall-clock time.

Formulas: the locomotion atoms of specs/loco/ (phi_foot, phi_riem, phi_keyframe as they are; phi_loco
and phi_stable use unbounded ``always``/``eventually`` and are rejected online with E601 by design),
three online forms of phi_loco built from the same defs (bounded future windows of 100-300 samples, a
nested one, and the past-time dual), and issue 6's ``G[0,T]((x>0) -> F[0,0.5](y<1))``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import stlc  # noqa: E402
from machine import machine_line  # noqa: E402
from stlc import ir  # noqa: E402

LOCO = os.path.join(ROOT, "specs", "loco")
#: CPU time of this process: on a shared machine wall-clock time also counts the time the process waits
#: for a core, which says nothing about either monitor. (--wall switches to wall-clock time.)
CLOCK = time.process_time
DT = 0.005  # 200 Hz trace (the simulator's 2 kHz loop samples its trace every few ticks)

LOCO_ONLINE = """
import "loco.stl"

# Online forms of phi_loco (the file's own phi_loco is unbounded: rejected online with E601).
spec loco_window = always[0, 1.5] foot_on_treadmill and eventually[0, 1] (at_keyframe and in_region)
spec loco_nested = always[0, 1.5] (foot_on_treadmill and eventually[0, 1] (at_keyframe and in_region))
spec loco_past = historically foot_on_treadmill and once[0, 1] (at_keyframe and in_region)
"""

ISSUE = """signal x, y
param T = 2
spec g_implies_f = always[0, T] ((x > 0) implies eventually[0, 0.5] (y < 1))
"""


# --------------------------------------------------------------------------- traces

def loco_trace(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    step = 0.35
    phase = np.mod(t, step)
    keyframe = (np.diff(np.floor(t / step), prepend=-1.0) > 0).astype(float)
    com_x = 0.5 * t + 0.01 * rng.standard_normal(n)
    foot_x = np.floor(t / step) * 0.5 * step + 0.1
    return {
        "com_x": com_x, "com_y": 0.05 * np.sin(math.pi * t / step), "com_vx": 0.5 + 0.05 * rng.standard_normal(n),
        "com_vy": 0.1 * np.cos(math.pi * t / step), "foot_x": foot_x,
        "foot_y": 0.15 * np.where(np.floor(t / step) % 2 == 0, 1.0, -1.0), "stance": np.ones(n),
        "swing_x": foot_x + 0.2, "swing_y": -0.15 * np.ones(n), "t_step": phase, "keyframe": keyframe,
        "sigma_x": 0.25 + 0.02 * rng.standard_normal(n), "sigma_y": -0.15 + 0.01 * rng.standard_normal(n),
        "pelvis_z": 0.9 + 0.01 * rng.standard_normal(n),
    }


def xy_trace(n: int, seed: int = 1) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"x": rng.standard_normal(n), "y": 1.0 + rng.standard_normal(n)}


# --------------------------------------------------------------------------- stlc core IR -> rtamt text

def _num(v: float) -> str:
    return repr(float(v))


def rtamt_term(t, params) -> str:
    if isinstance(t, ir.SignalRef):
        return t.name
    if isinstance(t, ir.Const):
        v = float(t.value)
        return _num(v) if v >= 0 else f"(0 - {_num(-v)})"
    if isinstance(t, ir.ParamRef):
        v = float(params[t.name])
        return _num(v) if v >= 0 else f"(0 - {_num(-v)})"
    if isinstance(t, ir.Neg):
        return f"(0 - {rtamt_term(t.arg, params)})"
    if isinstance(t, ir.BinOp):
        return f"({rtamt_term(t.lhs, params)} {t.op} {rtamt_term(t.rhs, params)})"
    if isinstance(t, ir.Pow):
        if t.exponent < 1:
            raise ValueError("no rtamt rendering of a non-positive power")
        base = rtamt_term(t.base, params)
        return "(" + " * ".join([base] * t.exponent) + ")"
    if isinstance(t, ir.Call) and t.func == "abs":
        return f"abs({rtamt_term(t.args[0], params)})"
    raise ValueError(f"no rtamt rendering of {t!r}")


def rtamt_formula(f, params) -> str:
    """A discretised core formula (bounds in samples) as rtamt text (period 1 s, so bounds = samples)."""
    if isinstance(f, ir.Predicate):
        return f"({rtamt_term(f.term, params)} >= 0)"
    if isinstance(f, ir.Not):
        return f"(not {rtamt_formula(f.arg, params)})"
    if isinstance(f, (ir.And, ir.Or)):
        op = " and " if isinstance(f, ir.And) else " or "
        return "(" + op.join(rtamt_formula(a, params) for a in f.args) + ")"
    if isinstance(f, ir.Iff):
        return f"({rtamt_formula(f.lhs, params)} iff {rtamt_formula(f.rhs, params)})"
    if isinstance(f, ir.Temporal):
        lo, hi = f.interval.lo, f.interval.hi
        iv = "" if (hi is None and lo == 0) else f"[{lo},{hi}]"
        if isinstance(f, (ir.Until, ir.Since)):
            return f"(({rtamt_formula(f.lhs, params)}) {f.keyword}{iv} ({rtamt_formula(f.rhs, params)}))"
        return f"({f.keyword}{iv}({rtamt_formula(f.arg, params)}))"
    raise ValueError(f"no rtamt rendering of {type(f).__name__}")


# --------------------------------------------------------------------------- timing

def time_stlc(doc, name, trace, repeats: int = 3, realtime: bool = False, native: bool = False):
    n = len(next(iter(trace.values())))
    mon = doc.online(name, DT, realtime=realtime, native=native)
    names = list(mon.signals)
    rows = [dict(zip(names, vals)) for vals in zip(*(trace[s].tolist() for s in names))]
    times = [i * DT for i in range(n)]
    best = math.inf
    for _ in range(repeats):
        mon = doc.online(name, DT, realtime=realtime, native=native)
        update = mon.update
        t0 = CLOCK()
        for t, row in zip(times, rows):
            update(t, row)
        best = min(best, (CLOCK() - t0) / n)
    best_step = math.inf
    for _ in range(repeats):
        mon = doc.online(name, DT)
        step = mon.step
        t0 = CLOCK()
        for row in rows:
            step(row)
        best_step = min(best_step, (CLOCK() - t0) / n)
    mon = doc.online(name, DT)
    update = mon.update
    per = []
    clock = time.perf_counter_ns
    for t, row in zip(times, rows):
        a = clock()
        update(t, row)
        per.append(clock() - a)
    # steady state only for the percentiles (the warm-up path has extra guards)
    steady = per[mon.latency:] or per
    return best, statistics.median(steady) * 1e-9, float(np.percentile(steady, 95)) * 1e-9, best_step, mon


def time_rtamt(text: str, signals: list[str], trace, n: int):
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for s in signals:
        spec.declare_var(s, "float")
    spec.declare_var("out", "float")
    spec.spec = f"out = {text}"
    spec.parse()
    spec.pastify()
    cols = [trace[s][:n].tolist() for s in signals]
    rows = [list(zip(signals, vals)) for vals in zip(*cols)]
    t0 = CLOCK()
    for k, row in enumerate(rows):
        spec.update(k, row)
    return (CLOCK() - t0) / n


# --------------------------------------------------------------------------- issue 16: sentil

PEER_SPECS = """signal x, y
spec f1 = (x < 0.5) and (x > -0.5)
spec f2 = always[0, 1000] ((x > 0.5) implies eventually[0, 100] (x < 0))
spec f3 = (x < 0.5) until[0, 1000] (x < 0)
spec f4 = always[0, 100] (x < 0.5) or always[100, 150] (x > 0)
spec b_body = (x > 0) implies eventually[0, 50] (y < 1)
"""
SENTIL = {"f1": "(x < 0.5) && (x > -0.5)", "f2": "G[0,1000](x > 0.5 -> F[0,100] x < 0)",
          "f3": "(x < 0.5) U[0,1000] (x < 0)", "f4": "G[0,100](x < 0.5) || G[100,150](x > 0)",
          "b_body": "G(x > 0 -> F[0,50] y < 1)"}


def chirp(n: int) -> dict[str, np.ndarray]:
    """A linear chirp in x (0.001 to 0.021 cycles per sample) and a slower one in y (mstlo's kind of trace)."""
    t = np.arange(n, dtype=float)
    return {"x": np.sin(2 * np.pi * (0.001 + 0.01 * t / n) * t),
            "y": 1.0 + np.cos(2 * np.pi * (0.002 + 0.005 * t / n) * t)}


def check_sentil(doc, name, trace, n) -> str:
    """Compare sentil's resolved values (or, for b, its upper bound) with stlc's; a note."""
    import sentil

    mon, peer = doc.online(name, 1.0), sentil.OnlineMonitor(SENTIL[name])
    ours, theirs, worst = {}, {}, 0.0
    running = math.inf
    for j in range(n):
        row = {s: float(trace[s][j]) for s in mon.signals}
        for t, v in mon.update(float(j), row):
            ours[round(t)] = v
            running = min(running, v)
        r = peer.update(float(j), row)
        if name == "b_body":
            if j >= mon.latency:
                worst = max(worst, abs(r.upper - running))
        elif r.resolved:
            theirs[j - mon.latency] = r.value
    if name == "b_body":
        return "equal" if worst <= 1e-12 else f"upper bound differs by {worst:.3g}"
    common = sorted(set(ours) & set(theirs))
    diff = max((abs(ours[k] - theirs[k]) for k in common), default=0.0)
    return f"equal ({len(common)} values)" if common and diff <= 1e-12 else f"differ by {diff:.3g} ({len(common)})"


def interleaved(doc, name, trace, n, repeats=7) -> dict[str, float]:
    """Per-sample CPU time of each monitor's loop, best of ``repeats`` rounds, the loops taking turns
    within each round (so a busy machine slows them alike): stlc ``update(t, dict)``, ``step(dict)`` and
    ``update_many`` on blocks of 100 and 1000 samples;
    sentil ``update(t, dict)`` (the same arguments as stlc's update; it returns a ``Robustness`` object)
    and ``update_packed(t, [values in its symbol order])``, its cheapest call, when sentil is importable."""
    signals = doc.online(name, 1.0).signals
    cols = {s: trace[s][:n].tolist() for s in signals}
    rows = [dict(zip(signals, vals)) for vals in zip(*(cols[s] for s in signals))]
    times = [float(j) for j in range(n)]
    loops = {"update": lambda: _loop2(doc.online(name, 1.0).update, times, rows),
             "step": lambda: _loop1(doc.online(name, 1.0).step, rows),
             "many100": lambda: _blocks(doc.online(name, 1.0), trace, n, 100),
             "many1000": lambda: _blocks(doc.online(name, 1.0), trace, n, 1000),
             "native": lambda: _loop2(doc.online(name, 1.0, native=True).update, times, rows),
             "native_step": lambda: _loop1(doc.online(name, 1.0, native=True).step, rows),
             "native_many1000": lambda: _blocks(doc.online(name, 1.0, native=True), trace, n, 1000)}
    try:
        import sentil
    except ImportError:
        sentil = None
    if sentil is not None:
        order = sorted(signals, key=sentil.OnlineMonitor(SENTIL[name]).symbol_index)
        packed = [list(v) for v in zip(*(cols[s] for s in order))]
        loops["sentil"] = lambda: _loop2(sentil.OnlineMonitor(SENTIL[name]).update, times, rows)
        loops["sentil_packed"] = lambda: _loop2(sentil.OnlineMonitor(SENTIL[name]).update_packed, times, packed)
    best = dict.fromkeys(loops, math.inf)
    for _ in range(repeats):
        for key, loop in loops.items():
            best[key] = min(best[key], loop() / n)
    return best


def _loop2(update, times, rows) -> float:
    t0 = CLOCK()
    for t, row in zip(times, rows):
        update(t, row)
    return CLOCK() - t0


def _blocks(mon, trace, n, block) -> float:
    times = np.arange(n, dtype=float)
    t0 = CLOCK()
    for i in range(0, n, block):
        mon.update_many(times[i:i + block], {s: trace[s][i:i + block] for s in mon.signals})
    return CLOCK() - t0


def _loop1(step, rows) -> float:
    t0 = CLOCK()
    for row in rows:
        step(row)
    return CLOCK() - t0


def peers_table(n: int) -> None:
    try:
        from importlib.metadata import version

        import sentil  # noqa: F401
        sentil_version = version("sentil")
    except ImportError:
        sentil_version = None
    doc = stlc.loads(PEER_SPECS)
    trace = chirp(n)
    global DT
    saved, DT = DT, 1.0
    print(f"\nissue 16 formulas, dt = 1, {n}-sample chirp; us per sample (CPU time; update, step and sentil: best "
          f"of 7 rounds, each monitor and call in turn; median/p95: per-update wall-clock timers); sentil "
          f"{sentil_version or 'not installed in this venv: its columns are n/a'}\n")
    print("| spec | latency | stlc update | median | p95 | step() | update_many/100 | update_many/1000 | "
          "native update | native step() | native update_many/1000 | sentil update | sentil update_packed | sentil / stlc update | "
          "sentil / native update | sentil packed / native step | sentil / update_many/1000 | values |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for name in SENTIL:
        _, med, p95, _, mon = time_stlc(doc, name, trace, repeats=1)
        best = interleaved(doc, name, trace, n)
        mean, step = best["update"], best["step"]
        b100, b1000 = best["many100"], best["many1000"]
        nat, nat_step = best["native"], best["native_step"]
        if sentil_version:
            peer, packed = best["sentil"], best["sentil_packed"]
            cells = (f"{peer * 1e6:.2f}", f"{packed * 1e6:.2f}", f"{peer / mean:.2f}x", f"**{peer / nat:.2f}x**",
                     f"{packed / nat_step:.2f}x", f"{peer / b1000:.1f}x", check_sentil(doc, name, trace, min(n, 5000)))
        else:
            cells = ("n/a",) * 6 + ("not checked",)
        print(f"| {name} | {mon.latency} | {mean * 1e6:.2f} | {med * 1e6:.2f} | {p95 * 1e6:.2f} | {step * 1e6:.2f} | "
              f"{b100 * 1e6:.2f} | {b1000 * 1e6:.2f} | {nat * 1e6:.2f} | {nat_step * 1e6:.2f} | "
              f"{best['native_many1000'] * 1e6:.2f} | "
              + " | ".join(cells) + " |")
    DT = saved


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples")
    ap.add_argument("--samples", type=int, default=None, help="stlc samples per formula (default 20000)")
    ap.add_argument("--rtamt-samples", type=int, default=None, help="rtamt samples per formula (default 2000)")
    ap.add_argument("--wall", action="store_true", help="time the means with wall-clock time instead of CPU time")
    ap.add_argument("--peers-only", action="store_true", help="only the issue-16 table against sentil")
    args = ap.parse_args(argv)
    global CLOCK
    if args.wall:
        CLOCK = time.perf_counter
    n = args.samples or (4000 if args.quick else 20000)
    if args.peers_only:
        print(machine_line())
        peers_table(n)
        return 0
    n_rt = args.rtamt_samples or (500 if args.quick else 2000)

    loco_doc = stlc.loads(LOCO_ONLINE, os.path.join(LOCO, "_bench_online.stl"))
    issue_doc = stlc.loads(ISSUE)
    cases = [(loco_doc, s, loco_trace) for s in ("phi_foot", "phi_riem", "phi_keyframe", "loco_window",
                                                  "loco_nested", "loco_past")]
    cases.append((issue_doc, "g_implies_f", xy_trace))

    try:
        import rtamt  # noqa: F401
        have_rtamt = True
    except ImportError:
        have_rtamt = False

    rows = []
    for doc, name, make in cases:
        trace = make(max(n, n_rt))
        mean, med, p95, step, mon = time_stlc(doc, name, {k: v[:n] for k, v in trace.items()})
        rt_mean = time_stlc(doc, name, {k: v[:n] for k, v in trace.items()}, repeats=1, realtime=True)[0]
        nat_mean = time_stlc(doc, name, {k: v[:n] for k, v in trace.items()}, native=True)[0]
        formula = doc.discretised(name, DT)
        n_pred = sum(1 for x in _walk(formula) if isinstance(x, ir.Predicate))
        n_temp = sum(1 for x in _walk(formula) if isinstance(x, ir.Temporal))
        rt = None
        if have_rtamt:
            try:
                text = rtamt_formula(formula, doc.param_env())
                rt = time_rtamt(text, list(mon.signals), trace, n_rt)
            except Exception as exc:  # report, never hide: a formula rtamt cannot parse gets a note
                print(f"rtamt failed on {name}: {type(exc).__name__}: {exc}", file=sys.stderr)
        rows.append((name, n_pred, n_temp, mon.latency, mean, med, p95, step, rt_mean, nat_mean, rt))

    clock = "wall-clock" if CLOCK is time.perf_counter else "CPU"
    print(machine_line())
    print(f"stlc.online vs rtamt {_rtamt_version()} online (pastified, discrete time), dt = {DT} s, "
          f"{n} samples per formula for stlc, {n_rt} for rtamt; Python {sys.version.split()[0]}; means in "
          f"{clock} time (best of 3 for stlc), median/p95 of per-update wall-clock times (steady state)\n")
    print("| spec | predicates | temporal ops | latency (samples) | stlc update mean us/sample | median | p95 | "
          "stlc step() mean | stlc realtime=True mean | stlc native=True mean | rtamt mean us/sample | "
          "rtamt / stlc update | rtamt / native |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, n_pred, n_temp, lat, mean, med, p95, step, rt_mean, nat_mean, rt in rows:
        rts = f"{rt * 1e6:.1f}" if rt is not None else "n/a"
        ratio = f"{rt / mean:.0f}x" if rt is not None else "n/a"
        nat_ratio = f"{rt / nat_mean:.0f}x" if rt is not None else "n/a"
        print(f"| {name} | {n_pred} | {n_temp} | {lat} | {mean * 1e6:.2f} | {med * 1e6:.2f} | {p95 * 1e6:.2f} | "
              f"{step * 1e6:.2f} | {rt_mean * 1e6:.2f} | {nat_mean * 1e6:.2f} | {rts} | {ratio} | {nat_ratio} |")
    peers_table(n)
    print("\nphi_loco / phi_stable (unbounded always/eventually) online:")
    try:
        loco_doc.online("phi_loco", DT)
    except stlc.SpecError as exc:
        print("    " + exc.render().replace("\n", "\n    "))
    return 0


def _walk(f):
    seen = set()
    stack = [f]
    while stack:
        x = stack.pop()
        if id(x) in seen:
            continue
        seen.add(id(x))
        yield x
        stack.extend(c for c in x.children() if isinstance(c, ir.Formula))


def _rtamt_version() -> str:
    try:
        from importlib.metadata import version

        return version("rtamt")
    except Exception:
        return "?"


if __name__ == "__main__":
    sys.exit(main())
