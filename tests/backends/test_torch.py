"""The torch backend against the numpy reference monitor: values (Standard and LogSumExp, float64, to
1e-9), the smooth bounds, gradients against finite differences, batching, float32, errors, the CLI."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
stlc_torch = pytest.importorskip("stlc_torch")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import stlc  # noqa: E402
from stlc.backend import robustness  # noqa: E402
from stlc.diagnostics import SpecError, TraceError  # noqa: E402
from stlc.semantics import LogSumExp, Standard  # noqa: E402
from stlc_torch import TorchBackend, TorchOps  # noqa: E402
from stlc_torch.ops import block_window, smooth_until_scan  # noqa: E402

# st.recursive's lazy strategies have long reprs; hypothesis warns about printing them
pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")

ROOT = Path(__file__).resolve().parents[2]
BACKEND = TorchBackend()
SIGNALS = ("x", "y", "z")
HEADER = "signal x, y, z\nparam c = 0.5\n"
TOL = dict(rtol=1e-9, atol=1e-9)


def torch_rho(doc, name, signals, semantics=Standard(), **options):
    options.setdefault("check_horizon", False)
    return robustness(BACKEND, doc, name, signals, 1.0, semantics=semantics, **options)


def numpy_rho(doc, name, signals, semantics=Standard()):
    return doc.robustness(name, signals, 1.0, semantics=semantics, check_horizon=False)


def assert_same(doc, got, ref):
    np.testing.assert_allclose(got.detach().numpy(), ref, **TOL)


def as_tensors(signals, dtype=torch.float64, requires_grad=False):
    return {k: torch.tensor(np.asarray(v), dtype=dtype, requires_grad=requires_grad) for k, v in signals.items()}


# ------------------------------------------------------------------------ hand cases

HAND = {
    "alw": "always[0, 2] (x > 0)",
    "ev_clip": "eventually[1, 3] (x > 0)",
    "alw_unb": "always (x < 1)",
    "ev_lo_unb": "eventually[2, inf] (y > 0)",
    "hist": "historically[1, 2] (x > -1)",
    "once_unb": "once (y > 1)",
    "until_b": "(x > 0) until[1, 3] (y > 1)",
    "until_u": "(x > 0) until (y > 1)",
    "since_b": "(x > 0) since[0, 2] (y > 1)",
    "since_u": "(x > 0) since[1, inf] (y > 1)",
    "respond": "always[0, 3] ((x > 0) implies eventually[0, 2] (y < 1))",
    "equiv": "(x > 0) iff (y > 0)",
    "consts": "(true and x > 0) or (false until y > 0)",
    "terms": "abs(x - y) ^ 2 / (1 + z ^ 2) <= sqrt(max(z, 0)) + min(x, y) * c",
    "nested": "always[0, 4] (eventually[1, 2] (x > c) or historically[0, 1] (y < -c))",
}
HAND_TRACE = {"x": [1.0, -2.0, 3.0, 0.5, -1.0, 2.0, 0.0, 4.0],
              "y": [0.0, 2.0, -1.0, 1.5, 3.0, -2.0, 1.0, 0.5],
              "z": [0.3, -0.2, 1.0, 0.0, 2.0, -1.0, 0.5, 0.1]}


def hand_doc():
    return stlc.loads(HEADER + "".join(f"spec {k} = {v}\n" for k, v in HAND.items()))


@pytest.mark.parametrize("name", list(HAND))
@pytest.mark.parametrize("semantics", [Standard(), LogSumExp(4.0)], ids=str)
def test_hand_cases_equal_numpy(name, semantics):
    doc = hand_doc()
    ref = numpy_rho(doc, name, HAND_TRACE, semantics)
    got = torch_rho(doc, name, as_tensors(HAND_TRACE), semantics)
    assert got.dtype == torch.float64 and got.shape == (8,)
    np.testing.assert_allclose(got.numpy(), ref, **TOL)


try:
    from conformance import check_row, conformance_params
except ImportError:  # pragma: no cover - the table lives in tests/language (tests/conftest.py adds it)
    conformance_params = None


@pytest.mark.skipif(conformance_params is None, reason="the conformance table is not importable")
@pytest.mark.parametrize("row", conformance_params() if conformance_params else [])
@pytest.mark.parametrize("inputs", ["tensor", "numpy"])
def test_conformance_table(row, inputs):
    def run(doc, name, signals, dt):
        if inputs == "tensor":
            signals = as_tensors(signals)
        return robustness(BACKEND, doc, name, signals, dt, check_horizon=row.check_horizon)

    check_row(row, run)


def test_known_values():
    doc = stlc.loads("signal x\nspec s = always[0, 1] (x > 0)\nspec u = (x > 0) until[0, 2] (x > 2)")
    x = torch.tensor([3.0, 2.0, 5.0], dtype=torch.float64)
    assert torch_rho(doc, "s", {"x": x}).tolist() == [2.0, 2.0, 5.0]
    # u at 0: max over k' in [0, 2] of min(x_k' - 2, min x on [0, k'-1])
    assert torch_rho(doc, "u", {"x": x}).tolist() == [2.0, 2.0, 3.0]


# ------------------------------------------------------------------------ property tests

ATOMS = ["x > {c}", "y < {c}", "x - y >= {c}", "x * z <= {c}", "abs(z) < {c}", "x + 2 * y > {c}"]
UNARY = ["always", "eventually", "historically", "once"]
BINARY = ["until", "since"]


@st.composite
def intervals(draw):
    kind = draw(st.sampled_from(["none", "bounded", "bounded", "lo_inf"]))
    lo = draw(st.integers(0, 6))
    if kind == "none":
        return ""
    if kind == "lo_inf":
        return f"[{lo}, inf]"
    return f"[{lo}, {lo + draw(st.integers(0, 8))}]"


def formulas(constants=True):
    consts = st.sampled_from(["-1", "-0.5", "0", "0.25", "1", "c"])
    atom = st.builds(lambda a, c: a.format(c=c), st.sampled_from(ATOMS), consts)
    if constants:
        atom = st.one_of(atom, atom, atom, atom, atom, st.sampled_from(["true", "false"]))

    def extend(inner):
        return st.one_of(
            st.builds(lambda f: f"not ({f})", inner),
            st.builds(lambda a, b, op: f"({a}) {op} ({b})", inner, inner,
                      st.sampled_from(["and", "or", "implies", "iff"])),
            st.builds(lambda op, iv, f: f"{op}{iv} ({f})", st.sampled_from(UNARY), intervals(), inner),
            st.builds(lambda a, op, iv, b: f"({a}) {op}{iv} ({b})", inner, st.sampled_from(BINARY),
                      intervals(), inner),
        )

    return st.recursive(atom, extend, max_leaves=6)


@st.composite
def traces(draw, max_n=24):
    n = draw(st.integers(1, max_n))
    values = st.floats(-4, 4, allow_nan=False, width=64)
    return {s: np.array(draw(st.lists(values, min_size=n, max_size=n))) for s in SIGNALS}


PROPERTY = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@PROPERTY
@given(formulas(), traces())
def test_standard_equals_numpy(text, trace):
    doc = stlc.loads(HEADER + f"spec s = {text}\n")
    ref = numpy_rho(doc, "s", trace)
    got = torch_rho(doc, "s", as_tensors(trace))
    assert_same(doc, got, ref)


@PROPERTY
@given(formulas(), traces(), st.sampled_from([0.5, 2.0, 10.0]))
def test_logsumexp_equals_numpy(text, trace, k):
    doc = stlc.loads(HEADER + f"spec s = {text}\n")
    ref = numpy_rho(doc, "s", trace, LogSumExp(k))
    got = torch_rho(doc, "s", as_tensors(trace), LogSumExp(k))
    assert_same(doc, got, ref)


@settings(max_examples=60, deadline=None)
@given(traces(), st.sampled_from(UNARY), st.integers(0, 4), st.integers(0, 6),
       st.sampled_from([1.0, 5.0]))
def test_smooth_window_bounds(trace, op, lo, length, k):
    """min - log(m)/k <= min_k <= min and max <= max_k <= max + log(m)/k over a window of m samples."""
    doc = stlc.loads(HEADER + f"spec s = {op}[{lo}, {lo + length}] (x - y > 0)\n")
    exact = torch_rho(doc, "s", as_tensors(trace)).numpy()
    smooth = torch_rho(doc, "s", as_tensors(trace), LogSumExp(k)).numpy()
    n = len(trace["x"])
    future = op in ("always", "eventually")
    for i in range(n):
        first, last = (i + lo, i + lo + length) if future else (i - lo - length, i - lo)
        m = len(range(max(first, 0), min(last, n - 1) + 1))
        if m == 0:
            assert smooth[i] == exact[i] and math.isinf(exact[i])
            continue
        slack = math.log(m) / k + 1e-12
        if op in ("always", "historically"):
            assert exact[i] - slack <= smooth[i] <= exact[i] + 1e-12
        else:
            assert exact[i] - 1e-12 <= smooth[i] <= exact[i] + slack


@settings(max_examples=40, deadline=None)
@given(traces(), st.integers(2, 5), st.sampled_from([1.0, 5.0]))
def test_smooth_conjunction_bounds(trace, m, k):
    atoms = [f"x > {i / 2}" for i in range(m)]
    doc = stlc.loads(HEADER + f"spec a = {' and '.join(atoms)}\nspec o = {' or '.join(atoms)}\n")
    for name, sign in (("a", -1), ("o", 1)):
        exact = torch_rho(doc, name, as_tensors(trace)).numpy()
        smooth = torch_rho(doc, name, as_tensors(trace), LogSumExp(k)).numpy()
        gap = sign * (smooth - exact)
        assert np.all(gap >= -1e-12) and np.all(gap <= math.log(m) / k + 1e-12)


# ------------------------------------------------------------------------ kernels


@pytest.mark.parametrize("kind", ["min", "max", "lse"])
@pytest.mark.parametrize("n,w", [(1, 1), (7, 3), (10, 5), (16, 4), (33, 32), (50, 7)])
def test_block_window_matches_brute_force(kind, n, w):
    x = torch.randn(3, n, dtype=torch.float64)
    identity = {"min": math.inf, "max": -math.inf, "lse": -math.inf}[kind]
    got = block_window(x, w, kind, identity)
    agg = {"min": lambda v: v.min(-1).values, "max": lambda v: v.max(-1).values,
           "lse": lambda v: torch.logsumexp(v, -1)}[kind]
    want = torch.stack([agg(x[:, i:i + w]) for i in range(n)], -1)
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("future", [True, False])
@pytest.mark.parametrize("k", [0.5, 10.0, 100.0])
def test_moebius_scan_equals_the_loop(future, k):
    """The O(log n)-step smooth until equals the sequential recurrence, even on long traces."""
    g = torch.randn(2, 1000, dtype=torch.float64) * 3
    f = torch.randn(2, 1000, dtype=torch.float64) * 3 + 1
    ops = TorchOps(1000, torch.float64)
    loop = ops.recurrence(f, g, LogSumExp(k), future)
    scan = smooth_until_scan(f, g, k, future)
    torch.testing.assert_close(scan, loop, rtol=1e-9, atol=1e-9)
    scan32 = smooth_until_scan(f.float(), g.float(), k, future)
    torch.testing.assert_close(scan32.double(), loop, rtol=1e-5, atol=1e-5)


def test_windows_use_linear_memory():
    """No O(n^2) (or O(n w)) intermediate: a 1e5-sample, width-5e4 window saves only O(n) tensors."""
    n, w = 100_000, 50_000
    x = torch.randn(n, dtype=torch.float64, requires_grad=True)
    sizes = []

    def pack(t):
        sizes.append(t.numel())
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        y = block_window(x, w, "max", -math.inf)
        y.sum().backward()
    assert max(sizes) <= 3 * n and sum(sizes) <= 20 * n


# ------------------------------------------------------------------------ gradients

GRAD_SPECS = [
    "always[0, 3] ((x > 0) implies eventually[0, 2] (y < 1))",
    "(x > -1) until[1, 4] (y > 0.5)",
    "(x > -1) until (y > 0.5)",
    "(x - z > 0) since[0, 3] (y > 0)",
    "(x > 0) since (y > 1)",
    "historically[1, 3] (x * y < 1) or once (abs(z) < 0.2)",
    "(x > 0) iff eventually[0, 5] (y > 0)",
]


def _grad_doc():
    return stlc.loads(HEADER + "".join(f"spec g{i} = {t}\n" for i, t in enumerate(GRAD_SPECS)))


def _gradcheck(doc, name, semantics, n=10, seed=0):
    gen = torch.Generator().manual_seed(seed)
    inputs = tuple(torch.randn(2, n, dtype=torch.float64, generator=gen, requires_grad=True) for _ in SIGNALS)
    with torch.no_grad():
        finite = torch.isfinite(torch_rho(doc, name, dict(zip(SIGNALS, inputs)), semantics))

    def fn(*xs):
        return torch_rho(doc, name, dict(zip(SIGNALS, xs)), semantics)[finite]

    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-6, rtol=1e-4)


@pytest.mark.parametrize("index", range(len(GRAD_SPECS)))
@pytest.mark.parametrize("k", [1.0, 5.0])
def test_logsumexp_gradients_match_finite_differences(index, k):
    _gradcheck(_grad_doc(), f"g{index}", LogSumExp(k))


@pytest.mark.parametrize("index", range(len(GRAD_SPECS)))
def test_standard_gradients_match_finite_differences(index):
    # random continuous traces have no ties (almost surely), so the robustness is differentiable there
    _gradcheck(_grad_doc(), f"g{index}", Standard(), seed=index + 1)


@pytest.mark.parametrize("semantics", [Standard(), LogSumExp(3.0)], ids=str)
def test_no_nan_gradients_with_infinities(semantics):
    """true/false and empty windows at the trace's end give infinite robustness, never NaN gradients."""
    doc = stlc.loads(HEADER + "spec s = eventually[2, 4] (always[3, 5] (x > 0) and true) or "
                              "((false or y > 0) until[1, 2] once[2, inf] (x > y)) or "
                              "historically[0, 2] (x > 0 iff true)\n")
    x = torch.randn(3, 6, dtype=torch.float64, requires_grad=True)
    y = torch.randn(3, 6, dtype=torch.float64, requires_grad=True)
    rho = torch_rho(doc, "s", {"x": x, "y": y}, semantics)
    rho[torch.isfinite(rho)].sum().backward()
    assert torch.isfinite(x.grad).all() and torch.isfinite(y.grad).all()


def test_param_tensor_gets_a_gradient_per_trace():
    doc = stlc.loads(HEADER + "spec s = always[0, 2] (x > c)\n")
    x = torch.tensor([[1.0, 2.0, 3.0], [0.0, -1.0, 4.0]], dtype=torch.float64)
    c = torch.tensor([[0.5], [0.0]], dtype=torch.float64, requires_grad=True)
    rho = torch_rho(doc, "s", {"x": x}, params={"c": c})
    assert rho[:, 0].tolist() == [0.5, -1.0]
    rho[:, 0].sum().backward()
    assert c.grad.flatten().tolist() == [-1.0, -1.0]


# ------------------------------------------------------------------------ batching, dtypes, inputs


@pytest.mark.parametrize("semantics", [Standard(), LogSumExp(2.0)], ids=str)
def test_batching_equals_looping(semantics):
    doc = hand_doc()
    batch = {s: torch.randn(5, 20, dtype=torch.float64) for s in SIGNALS}
    for name in HAND:
        together = torch_rho(doc, name, batch, semantics)
        assert together.shape == (5, 20)
        for b in range(5):
            alone = torch_rho(doc, name, {s: v[b] for s, v in batch.items()}, semantics)
            torch.testing.assert_close(together[b], alone, rtol=1e-12, atol=1e-12)


def test_broadcast_batch_and_stacked_input():
    doc = hand_doc()
    x = torch.randn(4, 12, dtype=torch.float64)
    y = torch.randn(12, dtype=torch.float64)
    z = torch.zeros(12, dtype=torch.float64)
    rho = torch_rho(doc, "respond", {"x": x, "y": y, "z": z})
    assert rho.shape == (4, 12)
    stacked = torch.stack([x, y.expand(4, 12), z.expand(4, 12)], -1)  # (batch, time, signal)
    torch.testing.assert_close(torch_rho(doc, "respond", stacked), rho)


@pytest.mark.parametrize("semantics", [Standard(), LogSumExp(3.0)], ids=str)
def test_float32_works(semantics):
    doc = hand_doc()
    batch = {s: torch.randn(3, 40) for s in SIGNALS}
    for name in HAND:
        got = torch_rho(doc, name, {s: v.requires_grad_() for s, v in batch.items()}, semantics)
        assert got.dtype == torch.float32
        ref = torch_rho(doc, name, {s: v.detach().double() for s, v in batch.items()}, semantics)
        torch.testing.assert_close(got.detach().double(), ref, rtol=1e-4, atol=1e-4)
        got[torch.isfinite(got)].sum().backward()


def test_numpy_in_numpy_out_through_document():
    doc = hand_doc()
    got = doc.robustness("respond", HAND_TRACE, 1.0, backend="torch")
    assert isinstance(got, np.ndarray) and got.dtype == np.float64 and got.shape == (8,)
    np.testing.assert_allclose(got, doc.robustness("respond", HAND_TRACE, 1.0), **TOL)


def test_extern_function():
    doc = stlc.loads("signal x, y\nextern def dist(a, b)\nspec s = always[0, 2] (dist(x, y) < 1)\n")
    doc.register("dist", lambda a, b: torch.abs(a - b), backend="torch")
    doc.register("dist", lambda a, b: np.abs(a - b), backend="numpy")
    trace = {"x": np.array([0.0, 1.0, 2.0, 0.5]), "y": np.array([0.5, 0.0, 2.5, 0.5])}
    np.testing.assert_allclose(torch_rho(doc, "s", as_tensors(trace)).numpy(), numpy_rho(doc, "s", trace), **TOL)


def test_missing_extern_is_a_diagnostic():
    doc = stlc.loads("signal x\nextern def f(a)\nspec s = f(x) > 0\n")
    with pytest.raises(SpecError) as err:
        torch_rho(doc, "s", {"x": torch.zeros(3)})
    assert err.value.codes == ["E232"] and "backend='torch'" in err.value.render()


def test_trace_errors():
    doc = stlc.loads("signal x, y\nspec s = always[0, 5] (x > y)\n")
    with pytest.raises(TraceError) as err:
        robustness(BACKEND, doc, "s", {"x": torch.zeros(3)}, 1.0)
    assert err.value.codes == ["E410"]
    with pytest.raises(TraceError) as err:
        robustness(BACKEND, doc, "s", {"x": torch.zeros(8), "y": torch.zeros(9)}, 1.0)
    assert err.value.codes == ["E413"]
    with pytest.raises(TraceError) as err:
        robustness(BACKEND, doc, "s", {"x": torch.zeros(3), "y": torch.zeros(3)}, 1.0)
    assert err.value.codes == ["E403"]
    assert robustness(BACKEND, doc, "s", {"x": torch.zeros(3), "y": torch.zeros(3)}, 1.0,
                              check_horizon=False).shape == (3,)
    # the Document forwards check_horizon to the backend
    assert doc.robustness("s", {"x": torch.zeros(3), "y": torch.zeros(3)}, 1.0, backend="torch",
                          check_horizon=False).shape == (3,)


def test_cli_check_through_torch(monkeypatch, capsys):
    """``stlc check --backend torch`` (a real process, through the entry point) exits 0 and prints the
    numpy monitor's robustness values."""
    proc = subprocess.run([sys.executable, "-m", "stlc", "check", "--backend", "torch", "specs/reach_avoid.stl",
                           "examples/reach_avoid.csv"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from stlc.cli import main

    monkeypatch.chdir(ROOT)
    assert main(["check", "specs/reach_avoid.stl", "examples/reach_avoid.csv"]) == 0
    numpy = capsys.readouterr().out
    robust = [line.split("at t")[0] for line in proc.stdout.splitlines()]
    assert robust == [line.split("at t")[0] for line in numpy.splitlines() if "decided by" not in line]


@pytest.mark.parametrize("future", [True, False])
@pytest.mark.parametrize("k", [0.5, 10.0])
def test_moebius_scan_with_infinite_operands_equals_the_loop(future, k):
    """Infinite operands (true, false, empty windows) get finite stand-ins that act exactly like them."""
    gen = torch.Generator().manual_seed(3)
    f = torch.randn(3, 400, dtype=torch.float64, generator=gen)
    g = torch.randn(3, 400, dtype=torch.float64, generator=gen) - 1
    for t, p in ((f, 0.1), (g, 0.1)):
        t[torch.rand(t.shape, generator=gen) < p] = math.inf
        t[torch.rand(t.shape, generator=gen) < p] = -math.inf
    f[0, 100:150], g[1, -40:] = math.inf, -math.inf  # long runs of each
    f[2, :], g[2, 200:] = -math.inf, math.inf
    loop = TorchOps(400, torch.float64).recurrence(f, g, LogSumExp(k), future)
    torch.testing.assert_close(smooth_until_scan(f, g, k, future), loop, rtol=1e-9, atol=1e-9)
