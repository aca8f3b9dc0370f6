"""Specs that read no signal (``true``, ``1 > 0``, windows over them): the trace still fixes the number of
samples, which :meth:`stlc.Document.check_signals` reports as ``CheckedSignals.n`` (no placeholder
signal), through numpy, the online monitor, every installed backend and ``stlc check --backend``."""

from __future__ import annotations

import json

import numpy as np
import pytest

import stlc
from stlc.document import CheckedSignals

INF = np.inf
DT = 0.1
N = 6
SPEC = """\
signal x
spec t = true
spec c = 1 > 0
spec a = always[0, 1] true
spec e = eventually[0.2, 0.3] (1 > 0)
spec h = historically[0.1, 0.2] (1 > 0)
spec s = x > 0
"""
TRACE = {"x": np.linspace(0.0, 1.0, N)}
#: the robustness of each constant spec at every sample of a 6-sample trace (windows clipped at the end:
#: eventually over an empty window is -inf; a past window before the start is empty: +inf for historically)
EXPECTED = {
    "t": [INF] * N,
    "c": [1.0] * N,
    "a": [INF] * N,
    "e": [1.0, 1.0, 1.0, 1.0, -INF, -INF],
    "h": [INF, 1.0, 1.0, 1.0, 1.0, 1.0],
}
BACKENDS = ["casadi", "torch", "cvxpy"]


@pytest.fixture(scope="module")
def doc():
    return stlc.loads(SPEC)


def _backend(name):
    pytest.importorskip(name)
    pytest.importorskip(f"stlc_{name}")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_check_signals_reports_the_length_without_a_placeholder(doc, name):
    checked = doc.check_signals(name, TRACE, DT, check_horizon=False)
    assert isinstance(checked, CheckedSignals)
    assert checked.n == N
    assert dict(checked.arrays) == {} and len(checked) == 0 and "__n__" not in checked
    assert doc.check_signals(name, {}, DT, check_horizon=False).n == 1   # no trace at all: one sample


def test_check_signals_is_still_a_mapping_of_the_arrays(doc):
    checked = doc.check_signals("s", {"x": [0, 1, 2]}, DT)
    assert checked.n == 3 and list(checked) == ["x"] and set(checked.keys()) == {"x"}
    assert checked["x"].dtype == float and checked["x"].tolist() == [0.0, 1.0, 2.0]
    assert checked.arrays["x"] is checked["x"]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_numpy_and_online(doc, name):
    from stlc.online import stream_signal

    rho = doc.robustness(name, TRACE, DT, check_horizon=False)
    assert rho.shape == (N,) and rho.tolist() == EXPECTED[name]
    assert stream_signal(doc, name, TRACE, DT, check_horizon=False).tolist() == EXPECTED[name]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_evaluate(doc, name):
    long = {"x": np.zeros(12)}   # evaluate checks the horizon: 1 s needs 11 samples
    _, rho, _ = doc.evaluate(name, long, DT)
    assert rho.shape == (12,) and rho.tolist() == doc.robustness(name, long, DT).tolist()
    assert rho[:4].tolist() == EXPECTED[name][:4]


def test_the_length_also_decides_the_horizon_check(doc):
    from stlc.diagnostics import TraceError

    assert doc.robustness("e", {"x": np.zeros(4)}, DT).tolist() == [1.0, 1.0, -INF, -INF]
    with pytest.raises(TraceError, match="E403"):
        doc.robustness("e", {"x": np.zeros(3)}, DT)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_backends(doc, backend, name):
    _backend(backend)
    rho = np.asarray(doc.robustness(name, TRACE, DT, backend=backend, check_horizon=False),
                     dtype=float).reshape(-1)
    assert rho.tolist() == EXPECTED[name]


def test_cvxpy_solve_fixed_takes_the_length(doc):
    _backend("cvxpy")
    from stlc_cvxpy import solve_fixed

    rho = solve_fixed(doc.discretised("e", DT), {}, n=N)
    assert rho.tolist() == EXPECTED["e"]


def test_torch_tensors(doc):
    _backend("torch")
    import torch

    rho = doc.robustness("e", {"x": torch.zeros(N, dtype=torch.float64)}, DT, backend="torch",
                         check_horizon=False)
    assert isinstance(rho, torch.Tensor) and rho.tolist() == EXPECTED["e"]
    assert rho.dtype == torch.float64   # the given tensors' dtype, though the spec reads none of them


@pytest.mark.parametrize("backend", ["numpy", *BACKENDS])
def test_cli_check_backend(tmp_path, backend):
    """``stlc check --backend``: the backend gets the trace's length, so ``e`` passes its horizon check."""
    if backend != "numpy":
        _backend(backend)
    from test_cli_language import stlc as run_stlc   # tests/language is on sys.path (tests/conftest.py)

    (tmp_path / "s.stl").write_text(SPEC)
    (tmp_path / "t.csv").write_text("time,x\n" + "".join(f"{k * DT:g},{x:g}\n" for k, x in enumerate(TRACE["x"])))
    p = run_stlc("check", "s.stl", "t.csv", "--spec", "e", "--spec", "c", "--json", "--backend", backend,
                 cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    results = {r["spec"]: r["robustness"] for r in json.loads(p.stdout)["results"]}
    assert results == {"e": 1.0, "c": 1.0}
