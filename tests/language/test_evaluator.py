"""The compiled offline evaluator (``doc.compiled(name, dt).evaluator()``, stlc/evaluator.py).

It must return the bits of the numpy monitor's lowering walk (``stlc.monitor.robustness_signal``
after ``check_signals``, the path ``doc.robustness`` took before it used the evaluator), equal a
hand-written numpy evaluation, 1-D and on a (B, N) batch, and give the same diagnostics for bad input."""

import numpy as np
import pytest

import stlc
from stlc.monitor import robustness_signal

SPECS = """
signal x, y
param c = 0.25
spec f1 = (x < 0.5) and (x > -0.5)
spec f2 = always[0, 40] ((x > 0.5) implies eventually[0, 7] (x < 0))
spec f3 = (x < 0.5) until[0, 30] (x < 0)
spec f4 = always[0, 10] (x < 0.5) or always[10, 15] (x > 0)
spec b = always ((x > 0) implies eventually[0, 5] (y < 1))
spec u = (x > -1) until[3, 9] (y > c)
spec uu = (x > -1) until (y > 1)
spec s = (x > -1) since[2, 6] (y > 0.5)
spec past = historically[0, 4] (x > -2) iff once[1, 3] (y < 0)
spec arith = abs(x - 2 * y) ^ 2 / (1 + y ^ 2) > c
spec bare = x > 0
spec nots = not (x > 0)
"""
NAMES = ["f1", "f2", "f3", "f4", "b", "u", "uu", "s", "past", "arith", "bare", "nots"]
DT = 1.0


@pytest.fixture(scope="module")
def doc():
    return stlc.loads(SPECS)


def trace(n, seed=0, batch=()):
    rng = np.random.default_rng(seed)
    return {"x": rng.uniform(-1.5, 1.5, (*batch, n)), "y": rng.uniform(-1.5, 1.5, (*batch, n))}


STANDARD = stlc.Standard()


def lowering_walk(doc, name, signals, semantics=STANDARD, params=None, check_horizon=False):
    """The numpy monitor as doc.robustness ran it before the evaluator: check, then the memo walk."""
    checked = doc.check_signals(name, signals, DT, check_horizon, batch=True)
    rho, _ = robustness_signal(doc.discretised(name, DT), checked.arrays, DT, semantics,
                               doc.param_env(params, numeric=True), doc.extern_functions(name), doc.sources,
                               n=checked.n, batch=checked.batch)
    return rho


@pytest.mark.parametrize("semantics", [stlc.Standard(), stlc.LogSumExp(4.0)], ids=str)
@pytest.mark.parametrize("name", NAMES)
def test_bits_equal_the_lowering_walk_and_doc_robustness(doc, name, semantics):
    for n in (1, 7, 64, 257):          # shorter and longer than every window
        for batch in ((), (3,)) if n > 1 else ((),):   # (3, 1) reads as a column: refused
            sig = trace(n, n, batch)
            ev = doc.compiled(name, DT).evaluator(semantics)
            got = ev(sig, check_horizon=False)
            want = lowering_walk(doc, name, sig, semantics)
            assert got.shape == want.shape == (*batch, n)
            np.testing.assert_array_equal(got, want)
            assert not np.signbit(got[got == 0]).any()
            np.testing.assert_array_equal(doc.robustness(name, sig, DT, semantics=semantics, check_horizon=False), got)


def _window(v, lo, hi, fn, fill):
    """fn over v[k+lo .. k+hi] (hi None: to the end), clipped; by explicit slices."""
    n = v.shape[-1]
    return np.array([fn(v[k + lo: n if hi is None else k + hi + 1]) if k + lo < n else fill for k in range(n)])


def _until(f, g, lo, hi):
    n = f.shape[0]
    out = np.full(n, -np.inf)
    for k in range(n):
        for kp in range(k + lo, n if hi is None else min(n, k + hi + 1)):
            out[k] = max(out[k], min(g[kp], f[k:kp].min(initial=np.inf)))
    return out


def hand(name, x, y):
    """Each spec written out by hand with plain loops (an independent second evaluation)."""
    mn = lambda v, lo, hi: _window(v, lo, hi, np.min, np.inf)
    mx = lambda v, lo, hi: _window(v, lo, hi, np.max, -np.inf)
    if name == "f1":
        return np.minimum(0.5 - x, x + 0.5)
    if name == "f2":
        return mn(np.maximum(0.5 - x, mx(-x, 0, 7)), 0, 40)
    if name == "f3":
        return _until(0.5 - x, -x, 0, 30)
    if name == "f4":
        return np.maximum(mn(0.5 - x, 0, 10), mn(x, 10, 15))
    if name == "b":
        return mn(np.maximum(-x, mx(1 - y, 0, 5)), 0, None)
    if name == "u":
        return _until(x + 1, y - 0.25, 3, 9)
    if name == "uu":
        return _until(x + 1, y - 1, 0, None)
    if name == "s":   # since: until in reversed time
        return _until((x + 1)[::-1], (y - 0.5)[::-1], 2, 6)[::-1]
    raise KeyError(name)


@pytest.mark.parametrize("name", ["f1", "f2", "f3", "f4", "b", "u", "uu", "s"])
def test_equals_a_hand_written_evaluation(doc, name):
    ev = doc.compiled(name, DT).evaluator()
    for n in (5, 50, 120):
        sig = trace(n, 100 + n)
        np.testing.assert_allclose(ev(sig, check_horizon=False), hand(name, sig["x"], sig["y"]), rtol=0, atol=1e-12)
        batch = trace(n, 200 + n, (2,))
        got = ev(batch, check_horizon=False)
        for i in range(2):
            np.testing.assert_allclose(got[i], hand(name, batch["x"][i], batch["y"][i]), rtol=0, atol=1e-12)


def test_planned_once_and_cached(doc):
    spec = doc.compiled("u", DT)
    assert spec.evaluator() is spec.evaluator() is spec.evaluator("standard") is spec.evaluator(stlc.Standard())
    other = spec.evaluator(params={"c": 0.75})
    assert other is not spec.evaluator() and other is spec.evaluator(params={"c": 0.75})
    sig = trace(30, 3)
    np.testing.assert_array_equal(other(sig), lowering_walk(doc, "u", sig, params={"c": 0.75}))
    np.testing.assert_array_equal(doc.robustness("u", sig, DT, params={"c": 0.75}), other(sig))


def test_inputs_are_not_aliased_or_changed(doc):
    sig = {"x": np.array([0.0, -0.0, 1.0, -2.0]), "y": np.zeros(4)}
    keep = {k: v.copy() for k, v in sig.items()}
    for name in ("bare", "nots"):
        out = doc.compiled(name, DT).evaluator()(sig)
        assert not any(np.shares_memory(out, v) for v in sig.values())
        out[:] = 7.0
    for k, value in sig.items():
        np.testing.assert_array_equal(value, keep[k])
        assert (np.signbit(value) == np.signbit(keep[k])).all()


BAD = [
    ("f1", {"z": np.ones(60)}),                                          # E410: no signal x
    ("b", {"x": np.ones(60), "y": np.ones(59)}),                          # E413: lengths
    ("b", {"x": np.ones((2, 60)), "y": np.ones((3, 60))}),                # E413: batches
    ("f1", {"x": np.ones((2, 3, 60))}),                                   # E411: shape
    ("f1", {"x": np.ones((60, 1))}),                                      # E411: a column
    ("f1", {"x": ["a"] * 60}),                                            # E411: text
    ("f1", {"x": np.r_[np.ones(30), np.nan, np.ones(29)]}),               # E412: NaN
    ("b", {"x": np.ones((2, 60)), "y": np.r_[np.ones(59), np.inf]}),      # E412: inf
    ("f2", {"x": np.ones(20)}),                                           # E403: too short
    ("f1", {"x": np.ones(0)}),                                            # E414: empty
    ("arith", {"x": np.ones(60), "y": np.full(60, 1e200)}),               # E402: inf / inf
    ("f1", {"x": np.full(60, 1e308) * np.r_[1.0, np.ones(59)]}),          # valid: finite
]


@pytest.mark.parametrize("name, sig", BAD)
def test_bad_input_gives_the_same_diagnostics(doc, name, sig):
    ev = doc.compiled(name, DT).evaluator()

    def outcome(fn):
        try:
            return "ok", fn()
        except stlc.TraceError as exc:
            return exc.codes, str(exc)

    got = outcome(lambda: ev(sig))
    want = outcome(lambda: lowering_walk(doc, name, sig, check_horizon=True))
    api = outcome(lambda: doc.robustness(name, sig, DT))
    if got[0] == "ok":
        assert want[0] == "ok"
        np.testing.assert_array_equal(got[1], want[1])
    else:
        assert got == want == api
        assert got[0]


def test_nan_from_a_term_names_the_term(doc):
    other = stlc.loads("signal x\nspec r = sqrt(x) > 1 or eventually[2, 2] (1 / (x - 3) > 0)\n")
    sig = {"x": np.array([4.0, 3.0, 5.0, -1.0, 9.0, 9.0])}
    with pytest.raises(stlc.TraceError) as exc:
        other.compiled("r", DT).evaluator()(sig)
    with pytest.raises(stlc.TraceError) as old:
        lowering_walk(other, "r", sig, check_horizon=True)
    assert exc.value.codes == old.value.codes == ["E402", "E402"]
    assert str(exc.value) == str(old.value)
    assert "square root of a negative number" in str(exc.value) and "division by zero" in str(exc.value)


@pytest.mark.parametrize("name", NAMES)
def test_signed_zeros_read_as_the_lowering_walk_reads_them(doc, name):
    """Traces full of exact zeros of both signs (and values that cancel to zero): the result never
    holds -0.0, whether or not the plan found that -0.0 could occur."""
    rng = np.random.default_rng(len(name))
    choices = np.array([0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 0.25, 2.0])
    sig = {"x": rng.choice(choices, 80), "y": rng.choice(choices, 80)}
    got = doc.compiled(name, DT).evaluator()(sig, check_horizon=False)
    want = lowering_walk(doc, name, sig)
    np.testing.assert_array_equal(got, want)
    assert not np.signbit(got[got == 0]).any() and not np.signbit(want[want == 0]).any()


@pytest.mark.parametrize("kind", ["min", "max"])
@pytest.mark.parametrize("future", [True, False])
def test_scipy_windows_equal_the_numpy_van_herk(kind, future):
    from stlc.monitor import sliding_extremum, sliding_window

    rng = np.random.default_rng(7)
    ufunc, identity = (np.minimum, np.inf) if kind == "min" else (np.maximum, -np.inf)
    for n, w in [(1, 1), (10, 1), (10, 3), (10, 9), (97, 10), (97, 96), (300, 64)]:
        for x in (rng.normal(size=n), rng.normal(size=(3, n)), np.where(rng.random(n) < 0.3, -np.inf, rng.normal(size=n))):
            want = sliding_extremum(x, w, ufunc, identity) if future else \
                sliding_extremum(x[..., ::-1], w, ufunc, identity)[..., ::-1]
            np.testing.assert_array_equal(sliding_window(x, w, kind, future), want)
