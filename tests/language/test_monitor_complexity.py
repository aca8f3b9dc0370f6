"""The numpy monitor's cost does not grow with the window: bounded always/eventually use the O(n)
van Herk / Gil-Werman sliding extremum (scipy's filters), until/since an O(n log min(n, w)) scan.

Asserted on the algorithm's structure (the number of array operations and the size of the arrays
they touch are the same for a window of 10 and of 10000 samples), plus one loose timing check."""

import time
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import stlc
from stlc import monitor
from stlc.monitor import NumpyOps, sliding_extremum

N = 100_000
DT = 0.01


class CountingOps(NumpyOps):
    """NumpyOps that counts each array operation and the number of elements it produces."""

    def __init__(self, n):
        super().__init__(n)
        self.calls = Counter()
        self.elements = 0

    def _count(self, name, out):
        self.calls[name] += 1
        self.elements += int(np.size(out))
        return out


for _name in ["full", "shift", "add", "sub", "mul", "div", "neg", "abs", "minimum", "maximum", "logaddexp",
              "scan", "sliding", "window_extremum", "broadcast"]:
    def _wrap(name):
        base = getattr(NumpyOps, name)

        def method(self, *args, **kwargs):
            return self._count(name, base(self, *args, **kwargs))

        return method

    setattr(CountingOps, _name, _wrap(_name))


class CountingNumpy:
    """``numpy`` as :mod:`stlc.monitor` sees it, with every in-place ``np.minimum``/``np.maximum`` call
    (the until/since doubling scan's) counted with the number of elements it writes."""

    def __init__(self):
        self.calls = 0
        self.elements = 0

    def __getattr__(self, name):
        real = getattr(np, name)
        if name not in ("minimum", "maximum"):
            return real
        box = self

        class Counted:
            def __call__(self, *args, **kwargs):
                out = real(*args, **kwargs)
                box.calls += 1
                box.elements += int(np.size(out))
                return out

            def __getattr__(self, attr):   # .accumulate, .reduce
                return getattr(real, attr)

            def __hash__(self):
                return hash(real)

            def __eq__(self, other):
                return other is real or other is self

        return Counted()


def profile(formula_text, window, monkeypatch):
    doc = stlc.loads(f"signal x, y\nspec phi = {formula_text.format(w=window * DT)}\n")
    formula = doc.discretised("phi", DT)
    rng = np.random.default_rng(0)
    signals = {"x": rng.normal(size=N), "y": rng.normal(size=N)}
    ops_box = {}
    sliding_calls = Counter()
    real_window = monitor.sliding_window
    counting_np = CountingNumpy()

    def counted_window(x, w, kind, future):
        sliding_calls[x.shape[-1]] += 1
        return real_window(x, w, kind, future)

    def make_ops(n):
        ops_box["ops"] = CountingOps(n)
        return ops_box["ops"]

    monkeypatch.setattr(monitor, "NumpyOps", make_ops)
    monkeypatch.setattr(monitor, "sliding_window", counted_window)
    monkeypatch.setattr(monitor, "np", counting_np)
    rho, _ = monitor.robustness_signal(formula, signals, DT)
    monkeypatch.undo()
    ops = ops_box["ops"]
    calls = ops.calls + Counter(scan_step=counting_np.calls)
    return calls, ops.elements + counting_np.elements, sliding_calls, rho


WINDOWS = [
    "always[0, {w}] (x > 0)",
    "eventually[0.05, {w}] (x > 0)",
    "historically[0, {w}] (x > 0)",
    "once[0.1, {w}] (x > 0)",
    "always[0, {w}] ((x > 0) implies eventually[0, {w}] (y < 1))",
]


@pytest.mark.parametrize("text", WINDOWS)
def test_operation_count_does_not_depend_on_the_window(text, monkeypatch):
    small = profile(text, 10, monkeypatch)
    large = profile(text, 10_000, monkeypatch)
    assert small[0] == large[0], (small[0], large[0])          # the same sequence of array operations
    assert large[1] <= small[1] * 1.01 + 10, (small[1], large[1])  # on arrays of the same total size
    assert small[2] == large[2] and large[2]                    # van Herk filter calls, on length-N arrays
    assert all(n == N for n in large[2])


@pytest.mark.parametrize("text", ["(x > 0) until[0.1, {w}] (y > 1)", "(x > 0) since[0, {w}] (y > 1)"])
def test_bounded_until_costs_log_of_its_window(text, monkeypatch):
    # the scan doubles its span until it covers the window: 3 element-wise passes per doubling, so a
    # window of 10^4 samples costs ceil(log2(10^4)) = 14 doublings at most, never more than unbounded
    small, large = profile(text, 10, monkeypatch), profile(text, 10_000, monkeypatch)
    unbounded = profile(text.replace("[0.1, {w}]", "").replace("[0, {w}]", ""), 10, monkeypatch)
    extra = large[0]["scan_step"] - small[0]["scan_step"]
    assert 0 < extra <= 3 * 14, (small[0], large[0])
    assert large[0]["scan_step"] <= unbounded[0]["scan_step"], (large[0], unbounded[0])
    assert large[1] <= small[1] + 3 * 14 * N, (small[1], large[1])


def test_until_scan_is_logarithmic_in_n(monkeypatch):
    calls = {}
    for n_exp in (10, 14):
        global N
        saved, N = N, 2 ** n_exp
        try:
            calls[n_exp] = sum(profile("(x > 0) until (y > 1)", 10, monkeypatch)[0].values())
        finally:
            N = saved
    # doubling: 3 passes per step, log2(n) steps -> 4 more steps for 16x more samples
    assert 0 < calls[14] - calls[10] <= 4 * 3, calls


def test_sliding_extremum_time_is_flat_in_the_window():
    x = np.random.default_rng(1).normal(size=N)

    def best(w):
        times = []
        for _ in range(5):
            t = time.perf_counter()
            sliding_extremum(x, w, np.minimum, np.inf)
            times.append(time.perf_counter() - t)
        return min(times)

    t10, t10k = best(10), best(10_000)
    assert t10k < 5 * t10 + 0.02, (t10, t10k)   # O(n * w) would be ~1000x


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=1, max_size=40), st.integers(1, 45),
       st.sampled_from(["min", "max"]))
def test_sliding_extremum_equals_a_loop(values, w, kind):
    x = np.array(values)
    ufunc, identity = (np.minimum, np.inf) if kind == "min" else (np.maximum, -np.inf)
    out = sliding_extremum(x, w, ufunc, identity)
    expected = [(min if kind == "min" else max)(values[i:i + w]) for i in range(len(values))]
    np.testing.assert_array_equal(out, expected)
