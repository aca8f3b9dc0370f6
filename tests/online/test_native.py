"""The native online monitor (``native=True``, :mod:`stlc.online.native`) against the Python program.

The Python program is the reference (itself tested against the offline monitor): every operation of a
random session -- updates on and off the time grid, missing, non-finite and non-numeric values, ints,
``t = None``, ``step``, ``update_many`` blocks on the numpy and on the loop path, ``finish`` and updates
after it -- must give the same result or raise the same error on both, and the final values must equal
the offline robustness. One compiled module per spec (compiled once, then cached).
"""

import math

import numpy as np
import pytest

import stlc
from stlc.diagnostics import TraceError
from stlc.online.native import _compiler

pytestmark = pytest.mark.skipif(_compiler() is None, reason="the native online monitor needs a C compiler and "
                                                            "Python's headers (Python.h)")

SPECS = """signal x, y
param c = 0.3
extern def sq(u)
spec terms = ((x + y) * 2 - y / 3 > 0.1) and (abs(x - y) < 1.5) or (sqrt(abs(x)) >= 0.3) and (min(x, y, 0.2) < max(y, -x))
spec powdiv = (x ^ 3 - y ^ -2 > -4) and (x / y < 2) or (x ^ 5 > 0.2)
spec f2 = always[0, 10] ((x > 0.5) implies eventually[0, 3] (x < 0))
spec windows = historically[2, 5] (x > -0.5) or once[1, 4] (y > 0.8) and eventually[2, 6] (x < y)
spec nested = always[1, 4] ((eventually[0, 3] (x > 0)) iff (y < 0.5))
spec untl = (x < 0.5) until[1, 6] (y > 0.2)
spec untl0 = (x < 0.5) until[0, 5] (y > 0.2)
spec untl_nested = always[0, 3] ((x > -1) until[0, 4] (eventually[0, 2] (y > 0.5))) or (x > 1.5) until[0, 2] (y < 0)
spec snc = (x > -0.8) since[0, 4] (y > 0.5)
spec past = once (x > 0.9) and historically (y > -0.95)
spec consts = true and (x > 0) or false
spec negs = not (always[0, 2] (x > 0)) and not (y > 0)
spec par = always[0, 3] (x > c)
spec ext = eventually[0, 2] (sq(x) < 0.5)
spec wide = always[0, 300] (x > -2.5) and eventually[0, 40] (y > 0)
"""
NAMES = ["terms", "powdiv", "f2", "windows", "nested", "untl", "untl0", "untl_nested", "snc", "past", "consts", "negs", "par", "ext", "wide"]
DT = 0.5


def _doc():
    doc = stlc.loads(SPECS)
    doc.register("sq", lambda u: u * u, backend="online")
    doc.register("sq", lambda u: u * u, backend="numpy")   # for the offline values
    return doc


def outcome(fn, *args):
    """What a call gives: its value, or the error's type and message."""
    try:
        return ("ok", fn(*args))
    except (TraceError, TypeError, ValueError) as exc:
        return ("error", type(exc).__name__, str(exc), getattr(exc, "partial", None))


def session(rng, n):
    """A random list of operations (what, arguments) for a monitor of signals x, y at DT."""
    ops, j = [], 0
    while j < n:
        r = rng.random()
        row = {"x": float(rng.normal()), "y": float(rng.normal())}
        t = 1.0 + j * DT
        if r < 0.55:
            ops.append(("update", t, row))
            j += 1
        elif r < 0.60:
            ops.append(("update", None, row))
            j += 1
        elif r < 0.64:
            ops.append(("update", t, {"x": int(rng.integers(-2, 3)), "y": np.float64(row["y"])}))
            j += 1
        elif r < 0.70:
            ops.append(("step", row))
            j += 1
        elif r < 0.73:
            ops.append(("update", t + 0.3 * DT, row))                       # off the grid: E602
        elif r < 0.75:
            ops.append(("update", t, {"x": row["x"]}))                      # no y: E410
        elif r < 0.77:
            ops.append(("update", t, {"x": math.nan, "y": 0.0}))            # E412
        elif r < 0.78:
            ops.append(("update", t, {"x": "1.0", "y": 0.0}))               # E411
        elif r < 0.79:
            ops.append(("samples",))
        else:
            m = int(rng.choice([1, 5, 30, 300]))
            m = min(m, n - j)
            block = {"x": rng.normal(size=m), "y": rng.normal(size=m)}
            if m > 1 and rng.random() < 0.25:   # a bad value inside the block: E412 there, the rest not fed
                bad = int(rng.integers(m))
                block["x"][bad] = math.nan
                ops.append(("many", [1.0 + (j + i) * DT for i in range(m)], block))
                j += bad                         # the samples before it are fed
                continue
            ops.append(("many", [1.0 + (j + i) * DT for i in range(m)], block))
            j += m
    ops.append(("finish",))
    ops.append(("update", 1.0 + n * DT, {"x": 0.0, "y": 0.0}))          # after finish: E605
    return ops


def play(mon, ops):
    out = []
    for op in ops:
        if op[0] == "update":
            out.append(outcome(mon.update, op[1], op[2]))
        elif op[0] == "step":
            out.append(outcome(mon.step, op[1]))
        elif op[0] == "many":
            out.append(outcome(mon.update_many, op[1], op[2]))
        elif op[0] == "samples":
            out.append(("samples", mon.samples, mon.time_of(mon.samples)))
        else:
            out.append(outcome(mon.finish))
    return out


@pytest.fixture(scope="module")
def doc():
    return _doc()


@pytest.mark.parametrize("name", NAMES)
def test_native_sessions_equal_the_python_program(doc, name):
    first = doc.online(name, DT, native=True)
    assert first.native, name
    rng = np.random.default_rng(sum(map(ord, name)))
    for trial in range(12):
        ops = session(rng, int(rng.integers(0, 80)))
        native, python = doc.online(name, DT, native=True), doc.online(name, DT)
        assert play(native, ops) == play(python, ops)


@pytest.mark.parametrize("name", ["f2", "windows", "nested", "untl", "untl0", "untl_nested", "wide"])
def test_native_stream_equals_the_offline_values(doc, name):
    rng = np.random.default_rng(7)
    n = 700
    trace = {"x": rng.normal(size=n), "y": rng.normal(size=n)}
    mon = doc.online(name, DT, native=True)
    got = []
    for j in range(n):
        got += mon.update(j * DT, {"x": float(trace["x"][j]), "y": float(trace["y"][j])})
    assert len(got) == n - mon.latency
    got += mon.finish()
    offline = doc.robustness(name, trace, DT, check_horizon=False)
    assert [t for t, _ in got] == pytest.approx(np.arange(n) * DT, abs=1e-9)
    np.testing.assert_array_equal([v for _, v in got], offline)   # bit for bit, as the Python program
    # the whole-trace path (stream_signal) through the native monitor's Python hand-over
    from stlc.online import stream_signal
    np.testing.assert_array_equal(stream_signal(doc, name, trace, DT, check_horizon=False, native=True), offline)


@pytest.mark.parametrize("name", NAMES)
def test_native_finish_runs_in_c_unless_a_python_operator_is_in_the_spec(doc, name):
    """``finish`` is the kernel's own (no hand-over) for a spec of C windows, untils and connectives:
    it returns the pairs and closes the monitor (E605 after it); a spec with an operator the C calls
    (since, until[a > 0, b], an unbounded past window) hands over (``None``), and Python finishes. Both
    give the offline values, which the sessions above compare with the Python program's."""
    doc.online(name, DT, native=True)   # the spec's first monitor builds its program (the plan); not this one
    mon = doc.online(name, DT, native=True)
    rng = np.random.default_rng(2)
    n = 50
    trace = {"x": rng.normal(size=n), "y": rng.normal(size=n)}
    got = []
    for j in range(n):
        got += mon.update(j * DT, {"x": float(trace["x"][j]), "y": float(trace["y"][j])})
    in_c = not any(k in name for k in ("untl", "snc", "past")) or name in ("untl0", "untl_nested")
    if not in_c:
        assert mon._native.finish() is None   # handed over, nothing done
    got += mon.finish()
    assert ("_run" not in vars(mon)) == in_c   # finished in C: the Python program was never built
    np.testing.assert_array_equal([v for _, v in got], doc.robustness(name, trace, DT, check_horizon=False))
    assert [t for t, _ in got] == pytest.approx(np.arange(n) * DT, abs=1e-12)
    assert mon.finish() == []
    with pytest.raises(TraceError, match="E605"):
        mon.update(n * DT, {"x": 0.0, "y": 0.0})


def test_a_clean_native_stream_never_builds_the_python_program(doc):
    """The first stamp sets t_0 in C and finish is C: a monitor fed clean samples from its first stamp to
    its end builds no Python program (the kernel's fresh state is the program's start); the first error
    builds it, with the state copied in, and the stream goes on with the same values as the Python
    program's (the sessions above compare every other path)."""
    rng = np.random.default_rng(4)
    n = 40
    rows = [{"x": float(v), "y": float(w)} for v, w in rng.normal(size=(n, 2))]
    doc.online("wide", DT, native=True)   # the spec's first monitor builds its program (the plan)
    clean, python = doc.online("wide", DT, native=True), doc.online("wide", DT)
    got = [clean.update(0.25 + j * DT, row) for j, row in enumerate(rows)] + [clean.finish()]
    assert "_run" not in vars(clean)
    assert got == [python.update(0.25 + j * DT, row) for j, row in enumerate(rows)] + [python.finish()]
    broken, python = doc.online("wide", DT, native=True), doc.online("wide", DT)
    for mon in (broken, python):
        mon.update(1.0, rows[0])
        with pytest.raises(TraceError, match="E602"):
            mon.update(1.2, rows[1])
    assert "_run" in vars(broken)
    assert [broken.update(1.0 + j * DT, r) for j, r in enumerate(rows[1:], 1)] + [broken.finish()] == \
        [python.update(1.0 + j * DT, r) for j, r in enumerate(rows[1:], 1)] + [python.finish()]
    numpy_stamp = doc.online("wide", DT, native=True)   # numpy's arithmetic decides t_0: the Python program
    assert numpy_stamp.update(np.float64(0.25), rows[0]) == [] and "_run" in vars(numpy_stamp)
    assert numpy_stamp.time_of(0) == 0.25


@pytest.mark.parametrize("native", [False, True])
def test_an_update_kept_without_its_monitor_says_so(doc, native):
    """``update = doc.online(...).update`` drops the monitor (its code reaches it weakly, so that a
    dropped monitor is freed at once): clean samples still stream, and a sample that needs the monitor
    (here an error to report) raises a RuntimeError that says what to keep, not an AttributeError."""
    update = doc.online("f2", DT, native=native).update
    assert update(0.0, {"x": 1.0, "y": 0.0}) == []
    with pytest.raises(RuntimeError, match="keep the monitor"):
        update(7.0, {"x": 1.0, "y": 0.0})


def test_native_realtime_windows_are_called_from_c(doc):
    rng = np.random.default_rng(3)
    ops = session(rng, 120)
    native = doc.online("windows", DT, native=True, realtime=True)
    assert native.native
    assert play(native, ops) == play(doc.online("windows", DT, realtime=True), ops)


def test_native_falls_back_with_a_warning_where_it_cannot_run(doc):
    with pytest.warns(RuntimeWarning, match="logsumexp"):
        mon = doc.online("f2", DT, semantics=stlc.LogSumExp(10.0), native=True)
    assert not mon.native
    with pytest.warns(RuntimeWarning, match="intervals"):
        mon = doc.online("f2", DT, intervals=True, native=True)
    assert not mon.native and mon.update(0.0, {"x": 1.0}) == []
    with pytest.raises(TypeError, match="native"):
        doc.online("f2", DT, native="yes")


def test_native_error_leaves_the_state_as_python_does(doc):
    """A failed sample consumes nothing, natively too: the same values after the error as without it."""
    mon, ref = doc.online("f2", DT, native=True), doc.online("f2", DT, native=True)
    rows = [{"x": math.sin(0.7 * j), "y": 0.0} for j in range(40)]
    a, b = [], []
    for j, row in enumerate(rows):
        if j == 20:
            with pytest.raises(TraceError, match="E412"):
                mon.update(j * DT, {"x": math.inf, "y": 0.0})
            with pytest.raises(TraceError, match="E602"):
                mon.update(j * DT + 0.2, row)
        a += mon.update(j * DT, row)
        b += ref.update(j * DT, row)
    assert a == b and mon.finish() == ref.finish()


@pytest.mark.parametrize("native", [False, True])
def test_monitors_of_one_spec_share_no_state(doc, native):
    """Monitors of a spec are built from one kept compile (``compiler_for``, renewed operators): fed
    different traces in turns, each gives its own trace's offline values."""
    rng = np.random.default_rng(11)
    n = 120
    traces = [{"x": rng.normal(size=n), "y": rng.normal(size=n)} for _ in range(3)]
    for name in ("untl", "snc", "windows", "past"):
        mons = [doc.online(name, DT, native=native) for _ in traces]
        got = [[] for _ in traces]
        for j in range(n):
            for mon, trace, out in zip(mons, traces, got):
                out += mon.update(j * DT, {"x": float(trace["x"][j]), "y": float(trace["y"][j])})
        for mon, trace, out in zip(mons, traces, got):
            out += mon.finish()
            np.testing.assert_array_equal([v for _, v in out], doc.robustness(name, trace, DT, check_horizon=False))


def test_native_reads_numpy_scalars_as_the_offline_monitor_reads_arrays(doc):
    """numpy's scalars (an int64 time stamp, float32 and int64 values: what iterating over arrays
    gives) are read as float(v) in C, the offline monitor's float64 view of the same arrays."""
    rng = np.random.default_rng(5)
    n = 60
    x = rng.normal(size=n).astype(np.float32)
    y = rng.integers(-2, 3, size=n)
    mon = doc.online("nested", 1.0, native=True)
    got = []
    for j, t in enumerate(np.arange(n)):
        got += mon.update(t, {"x": x[j], "y": y[j]})
    got += mon.finish()
    offline = doc.robustness("nested", {"x": x.astype(float), "y": y.astype(float)}, 1.0, check_horizon=False)
    np.testing.assert_array_equal([v for _, v in got], offline)


def test_native_monitors_are_garbage_collected(doc):
    """The kernel holds the Python program's closures, whose globals hold the monitor: a cycle the
    collector must be able to see through (the kernel type takes part in garbage collection)."""
    import gc

    from stlc.online import OnlineMonitor

    gc.collect()
    before = sum(type(o) is OnlineMonitor for o in gc.get_objects())
    for _ in range(20):
        mon = doc.online("f2", DT, native=True)
        mon.update(0.0, {"x": 1.0, "y": 0.0})
    del mon
    gc.collect()
    assert sum(type(o) is OnlineMonitor for o in gc.get_objects()) == before


@pytest.mark.parametrize("options", [{}, {"native": True}, {"intervals": True}, {"realtime": True}])
def test_a_dropped_monitor_is_freed_at_once(doc, options):
    """No reference cycle through a monitor (its generated code reaches it weakly): dropped, it is
    freed by reference counting, without waiting for a full collection (~60 ms here with the
    cyclic collector's whole heap to scan)."""
    import gc
    import weakref

    gc.collect()
    gc.disable()
    try:
        mon = doc.online("untl", DT, **options)
        mon.update(0.0, {"x": 1.0, "y": 0.0})
        mon.update_many([DT, 2 * DT], {"x": [1.0, 2.0], "y": [0.0, 0.5]})
        mon.finish()
        gone = weakref.ref(mon)
        del mon
        assert gone() is None
    finally:
        gc.enable()
