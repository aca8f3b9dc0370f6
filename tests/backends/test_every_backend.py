"""The hand-computed conformance table (tests/language/conformance.py) through every backend that
``stlc backends`` lists, and the smooth rows through every backend that declares LogSumExp.

A backend may refuse a row only with E510 (a sub-formula it cannot express, named with its span),
and only for the cvxpy backend's declared fragment; every other row must give the table's values.
This replaces the per-backend "has a rule" checks, which looked at the shared base class and so
could not fail."""

import pytest

import stlc
from conformance import CONFORMANCE, LOGSUMEXP, check_row, load_row
from stlc.backend import REGISTRY, get_backend
from stlc.diagnostics import BackendError

BACKENDS = [name for name in REGISTRY.names() if name != "numpy"]


def run(backend, semantics, row):
    def robustness(doc, name, signals, dt):
        return doc.robustness(name, signals, dt, semantics=semantics, backend=backend,
                              check_horizon=row.check_horizon)
    return robustness


def test_every_in_tree_backend_is_registered():
    assert {"casadi", "torch", "cvxpy"} <= set(BACKENDS)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("row", [pytest.param(r, id=r.name) for r in CONFORMANCE])
def test_backend_conforms(backend, row):
    try:
        check_row(row, run(backend, stlc.Standard(), row))
    except BackendError as exc:
        # only the LP/MILP encoding has a fragment: non-affine atoms (Pow, Call) and iff
        assert backend == "cvxpy" and exc.codes == ["E510"], exc
        assert exc.diagnostics[0].span, exc   # blames a located sub-formula


@pytest.mark.parametrize("backend", [b for b in BACKENDS if "logsumexp" in get_backend(b).semantics])
@pytest.mark.parametrize("row,k", [pytest.param(r, k, id=r.name) for r, k in LOGSUMEXP])
def test_backend_conforms_logsumexp(backend, row, k):
    check_row(row, run(backend, stlc.LogSumExp(k), row), tol=1e-7)


@pytest.mark.parametrize("backend", [b for b in BACKENDS if "logsumexp" not in get_backend(b).semantics])
def test_undeclared_semantics_is_refused_before_lowering(backend):
    row = CONFORMANCE[0]
    with pytest.raises(BackendError) as err:
        load_row(row).robustness(row.spec, row.signals, row.dt, semantics=stlc.LogSumExp(2.0), backend=backend)
    assert err.value.codes == ["E505"] and "supports: standard" in str(err.value)
