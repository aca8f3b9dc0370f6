"""The numpy monitor on a batch of traces: signals of shape (B, N) give (B, N) robustness in one call,
row b equal to the trace-by-trace value (the same arithmetic, so exactly), for every operator in the
conformance table and under both semantics."""

import numpy as np
import pytest

import stlc
from conformance import CONFORMANCE, load_row


def batch_of(row, rng, b=4):
    """b traces: the row's own, and b - 1 random ones of the same length (values in the row's range)."""
    out = {}
    for name, values in row.signals.items():
        values = np.asarray(values, dtype=float)
        others = rng.uniform(-5, 5, size=(b - 1, values.shape[0]))
        out[name] = np.vstack([values, others])
    return out


@pytest.mark.parametrize("semantics", [stlc.Standard(), stlc.LogSumExp(3.0)], ids=str)
# (B, 1) would read as a column vector, which is refused rather than guessed: one-sample rows stay out
@pytest.mark.parametrize("row", [pytest.param(r, id=r.name) for r in CONFORMANCE
                                 if r.signals and len(next(iter(r.signals.values()))) > 1])
def test_batch_rows_equal_single_traces(row, semantics):
    doc = load_row(row)
    batch = batch_of(row, np.random.default_rng(len(row.name)))
    got = doc.robustness(row.spec, batch, row.dt, semantics=semantics, check_horizon=row.check_horizon)
    assert got.shape == next(iter(batch.values())).shape
    for b in range(got.shape[0]):
        one = doc.robustness(row.spec, {s: v[b] for s, v in batch.items()}, row.dt, semantics=semantics,
                             check_horizon=row.check_horizon)
        np.testing.assert_array_equal(got[b], one)
    if isinstance(semantics, stlc.Standard):
        np.testing.assert_allclose(got[0], row.expected, atol=1e-9)   # the hand-computed row


def test_a_shared_signal_broadcasts_over_the_batch():
    doc = stlc.loads("signal x, y\nspec s = always[0, 1] (x > y)\n")
    x = np.array([[1.0, 2.0, 3.0], [0.0, -1.0, 4.0]])
    y = np.array([0.5, 0.5, 0.5])
    np.testing.assert_array_equal(doc.robustness("s", {"x": x, "y": y}, 1.0, check_horizon=False),
                                  [[0.5, 1.5, 2.5], [-1.5, -1.5, 3.5]])


def test_batch_errors_name_the_trace():
    doc = stlc.loads("signal x, y\nspec s = x > y\n")
    x = np.ones((3, 4))
    x[2, 1] = np.nan
    with pytest.raises(stlc.TraceError) as err:
        doc.robustness("s", {"x": x, "y": np.ones(4)}, 1.0)
    assert err.value.codes == ["E412"] and "sample 1, trace 2" in str(err.value)
    with pytest.raises(stlc.TraceError) as err:
        doc.robustness("s", {"x": np.ones((3, 4)), "y": np.ones((2, 4))}, 1.0)
    assert err.value.codes == ["E413"]
    with pytest.raises(stlc.TraceError) as err:
        doc.robustness("s", {"x": np.ones((3, 4, 2)), "y": np.ones(4)}, 1.0)
    assert err.value.codes == ["E411"] and "(B, N)" in str(err.value)
