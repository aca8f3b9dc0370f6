"""The compiled evaluator's standard-semantics kernels (stlc/evaluator.py, issue 16's fixed cost).

Under the standard semantics the evaluator runs ``+ - *``, ``-``, ``not``, ``and``/``or`` and the
min/max windows without the rule chain, and evaluates a window ``[lo, hi]`` on the part of the signal
it reads, straight into its result. These tests check that those kernels run (the chain is made to
fail), and that they give the bits of the lowering walk and the values of an explicit slice per
sample, for every window direction, kind, offset and length against traces shorter and longer than
the window, 1-D and batched."""

import itertools

import numpy as np
import pytest

import stlc
from stlc.lowering import Lowering
from stlc.monitor import robustness_signal

DT = 1.0
KINDS = {"always": (np.min, np.inf, True), "eventually": (np.max, -np.inf, True),
         "historically": (np.min, np.inf, False), "once": (np.max, -np.inf, False)}
BOUNDS = [(0, 0), (0, 2), (1, 1), (3, 5), (2, 11), (9, 12), (0, None)]
WINDOWS = {f"w{i}": (kind, lo, hi) for i, (kind, (lo, hi)) in enumerate(itertools.product(KINDS, BOUNDS))}


def window_text(kind, lo, hi):
    return kind if hi is None else f"{kind}[{lo}, {hi}]"


SPECS = "signal x, y, z\n" + "".join(
    f"spec {name} = {window_text(kind, lo, hi)} (x - 2 * y > 0.25)\n" for name, (kind, lo, hi) in WINDOWS.items()
) + """
spec many = (x > 0) and (y < 0.5) and not (z > 1) and eventually[1, 3] (x + y > 0)
spec anyof = (x > 0) or (-y > 0.5) or always[2, 4] (z * x < 1) or (x > y)
spec nested = always[0, 4] (eventually[2, 6] (x > 0) or historically[1, 3] (y < 0)) and once[0, 2] (z > -1)
spec pair = (x - y > 0) and (z < 1)
spec pairs = ((x > y) or (z * x < 1)) and ((y + z > 0) or not (x > 0.5))
spec shared = (x - y > 0) and ((x - y > 0) or (z < 0))
spec scalar = (x - 1 > 0) or (2 > 1)
"""
IN_PLACE = ["pair", "pairs", "shared", "scalar"]   # a two-operand and/or written into a fresh first operand


@pytest.fixture(scope="module")
def doc():
    return stlc.loads(SPECS)


def walk(doc, name, sig):
    """The numpy monitor's memoised lowering walk: the rule chain for every node."""
    checked = doc.check_signals(name, sig, DT, False, batch=True)
    rho, _ = robustness_signal(doc.discretised(name, DT), checked.arrays, DT, stlc.Standard(),
                               doc.param_env(None, numeric=True), {}, doc.sources, n=checked.n, batch=checked.batch)
    return rho


def by_slices(v, kind, lo, hi):
    """The window at every sample from its definition: ``fn`` over the samples ``[k+lo, k+hi]``
    (future) or ``[k-hi, k-lo]`` (past) inside the trace, the identity where there are none."""
    fn, identity, future = KINDS[kind]
    n = v.shape[-1]
    out = np.empty(n)
    for k in range(n):
        if future:
            first, last = k + lo, n - 1 if hi is None else min(n - 1, k + hi)
        else:
            first, last = 0 if hi is None else max(0, k - hi), k - lo
        out[k] = fn(v[first:last + 1]) if first <= last else identity
    return out


def trace(n, seed, batch=()):
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(-1.5, 1.5, (*batch, n)) for k in "xyz"}


@pytest.fixture
def no_chain(monkeypatch):
    """A fresh document whose evaluators are planned while every rule the kernels replace raises: a
    test passing with it ran the kernels."""
    def refuse(self, node, *args):
        raise AssertionError(f"the rule chain ran for {type(node).__name__}")
    for rule in ("apply_Temporal", "apply_And", "apply_Or", "apply_Not", "apply_Neg", "apply_BinOp"):
        monkeypatch.setattr(Lowering, rule, refuse)
    return stlc.loads(SPECS)


def test_windows_equal_their_definition(no_chain):
    for name, (kind, lo, hi) in WINDOWS.items():
        ev = no_chain.compiled(name, DT).evaluator()
        for n in (1, 2, 5, 12, 13, 14, 40):   # around lo, hi - lo + 1 and n - lo
            sig = trace(n, n)
            got = ev(sig, check_horizon=False)
            term = sig["x"] - 2 * sig["y"] - 0.25
            np.testing.assert_array_equal(got, by_slices(term, kind, lo, hi), err_msg=f"{name} n={n}")
            if n == 1:
                continue   # (3, 1) reads as a column: refused
            batch = trace(n, 50 + n, (3,))
            rows = ev(batch, check_horizon=False)
            assert rows.shape == (3, n)
            for i in range(3):
                term = batch["x"][i] - 2 * batch["y"][i] - 0.25
                np.testing.assert_array_equal(rows[i], by_slices(term, kind, lo, hi), err_msg=f"{name} n={n} row {i}")


@pytest.mark.parametrize("name", [*WINDOWS, "many", "anyof", "nested", *IN_PLACE])
def test_bits_equal_the_lowering_walk(doc, name):
    ev = doc.compiled(name, DT).evaluator()
    for n, batch in [(1, ()), (6, ()), (13, (2,)), (57, ())]:
        sig = trace(n, 7 * n, batch)
        got = ev(sig, check_horizon=False)
        want = walk(doc, name, sig)
        np.testing.assert_array_equal(got, want)
        assert got.shape == want.shape and not np.signbit(got[got == 0]).any()


def test_the_kernels_run_for_every_node_of_the_logic_specs(no_chain):
    for name in ("many", "anyof", "nested"):
        out = no_chain.compiled(name, DT).evaluator()(trace(30, 1), check_horizon=False)
        assert out.shape == (30,) and np.isfinite(out).any()


def test_a_result_never_aliases_a_signal(doc):
    """An ``or`` of two predicates that read the signals themselves: the result is a new array."""
    other = stlc.loads("signal x, y\nspec r = (x > 0) or (y > 0)\nspec w = always[0, 0] (x > 0)\n")
    sig = {"x": np.array([1.0, -2.0, 0.0]), "y": np.array([-1.0, 3.0, -0.0])}
    for name in ("r", "w"):
        out = other.compiled(name, DT).evaluator()(sig)
        assert not any(np.shares_memory(out, v) for v in sig.values())
    np.testing.assert_array_equal(other.compiled("r", DT).evaluator()(sig), [1.0, 3.0, 0.0])


@pytest.mark.parametrize("name", IN_PLACE)
def test_an_and_written_in_place_leaves_the_signals_alone(doc, name):
    """The in-place and/or writes only into an array the call allocated: the signals (1-D and
    batched, and a 1-D one beside batched ones) are unchanged, and a second call gives the same bits."""
    ev = doc.compiled(name, DT).evaluator()
    assert any("_into_first" in step[1].__qualname__ for step in ev._steps)   # planned in place
    for sig in (trace(40, 5), trace(40, 6, (3,)), {**trace(40, 7, (3,)), "z": trace(40, 8)["z"]}):
        before = {k: v.copy() for k, v in sig.items()}
        first = ev(sig, check_horizon=False)
        for k, v in sig.items():
            np.testing.assert_array_equal(v, before[k])
        np.testing.assert_array_equal(ev(sig, check_horizon=False), first)
        np.testing.assert_array_equal(first, walk(doc, name, sig))


def test_other_semantics_keep_the_chain(doc):
    """The kernels are for the standard semantics only: log-sum-exp windows still match the walk."""
    sig = trace(20, 3)
    for name in ("w2", "w9", "nested"):
        ev = doc.compiled(name, DT).evaluator(stlc.LogSumExp(3.0))
        checked = doc.check_signals(name, sig, DT, False, batch=True)
        want, _ = robustness_signal(doc.discretised(name, DT), checked.arrays, DT, stlc.LogSumExp(3.0),
                                    doc.param_env(None, numeric=True), {}, doc.sources, n=checked.n, batch=checked.batch)
        np.testing.assert_array_equal(ev(sig, check_horizon=False), want)
