"""The hand-computed conformance table (conformance.py) against the numpy reference monitor."""

import math

import numpy as np
import pytest

import stlc
from conformance import CONFORMANCE, LOGSUMEXP, check_row, conformance_params, load_row, numpy_robustness


@pytest.mark.parametrize("row", conformance_params())
def test_numpy_monitor_conforms(row):
    check_row(row, numpy_robustness())


@pytest.mark.parametrize("row,k", [pytest.param(r, k, id=r.name) for r, k in LOGSUMEXP])
def test_numpy_monitor_conforms_logsumexp(row, k):
    check_row(row, numpy_robustness(stlc.LogSumExp(k)))


def test_table_covers_every_operator():
    text = " ".join(r.spec_text for r in CONFORMANCE)
    for word in ["<", "<=", ">", ">=", "+", "-", "*", "/", "^", "abs(", "min(", "max(", "sqrt(", "true", "false",
                 "not", "and", "or", "implies", "iff", "always", "eventually", "historically", "once", "until", "wuntil",
                 "since", "G[", "F[", "H[", "O[", " U[", " S[", "param", "def", "inf]"]:
        assert word in text, word
    assert any(math.inf in r.expected for r in CONFORMANCE) and any(-math.inf in r.expected for r in CONFORMANCE)


def test_rows_with_clipping_are_the_ones_shorter_than_their_horizon():
    for row in CONFORMANCE:
        doc = load_row(row)
        n = len(next(iter(row.signals.values())))
        hor = doc.horizon(row.spec, row.dt)
        short = math.isfinite(hor) and n < hor + 1
        assert short == (not row.check_horizon), row.name


def test_horizon_check_rejects_a_short_trace():
    row = next(r for r in CONFORMANCE if r.name == "always_window_longer_than_trace")
    with pytest.raises(stlc.TraceError) as exc:
        load_row(row).robustness("phi", row.signals, row.dt)
    assert exc.value.codes == ["E403"]


def test_spec_without_signals_has_the_trace_length():
    # Bug B3: a spec that reads no signal got a length-1 robustness signal.
    doc = stlc.loads("signal x\nspec q = true\nspec r = always[0, 1] false\n")
    assert doc.robustness("q", {"x": [1.0, 2.0, 3.0]}, dt=1.0).shape == (3,)
    assert doc.robustness("r", {"x": [1.0, 2.0, 3.0]}, dt=1.0).shape == (3,)


def test_param_override_through_the_api_changes_terms_and_bounds():
    doc = stlc.loads("signal x\nparam c = 0.5\nparam w = 1\nspec phi = always[0, w] (x > c)\n")
    x = [1.0, -2.0, 3.0, 0.5, -1.0]
    # w = 1: min over [k, k+1] of x - 0.5 = [-2.5, -2.5, 0, -1.5, -1.5]
    np.testing.assert_allclose(doc.robustness("phi", {"x": x}, 1.0), [-2.5, -2.5, 0, -1.5, -1.5])
    # c = 0, w = 0: x itself
    np.testing.assert_allclose(doc.with_params(c=0, w=0).robustness("phi", {"x": x}, 1.0), x)
    np.testing.assert_allclose(stlc.loads(doc.sources[doc.file], params={"c": 1.0}).robustness("phi", {"x": x}, 1.0),
                               [-3, -3, -0.5, -2, -2])


def test_import_resolves_relative_to_the_file(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "common.stl").write_text("def pos(a) = a > 0\n")
    (tmp_path / "main.stl").write_text('import "lib/common.stl"\nsignal x\nspec phi = always[0, 2] pos(x)\n')
    doc = stlc.load(tmp_path / "main.stl")
    np.testing.assert_allclose(doc.robustness("phi", {"x": [1.0, -2.0, 3.0, 0.5, -1.0]}, 1.0), [-2, -2, -1, -1, -1])


@pytest.mark.parametrize("formula,horizon,history", [
    ("x > 0", 0, 0),
    ("always[0, 2] (x > 0)", 2, 0),
    ("eventually[1, 3] (x > 0)", 3, 0),
    ("always[0, 2] eventually[1, 3] (x > 0)", 5, 0),           # 2 + 3
    ("(x > 0) until[1, 2] (y > 0)", 2, 0),
    ("(x > 0) until[1, 2] eventually[0, 4] (y > 0)", 6, 0),     # 2 + max(0, 4)
    ("historically[0, 5] (x > 0)", 0, 5),
    ("always[0, 1] once[0, 2] (x > 0)", 1, 2),
    ("once[1, 2] always[0, 3] (x > 0)", 3, 2),                 # a past operator adds nothing to the future
    ("(x > 0) since[0, 4] (y > 0)", 0, 4),
    ("eventually (x > 0)", math.inf, 0),
    ("always[2, inf] (x > 0)", math.inf, 0),
    ("historically (x > 0)", 0, math.inf),
    ("x > 0 and always[0, 3] (y > 0) or eventually[0, 1] (x > 1)", 3, 0),
    ("not always[0, 2] (x > 0) iff eventually[0, 4] (y > 0)", 4, 0),
])
def test_horizon_by_hand(formula, horizon, history):
    doc = stlc.loads(f"signal x, y\nspec phi = {formula}\n")
    assert doc.horizon("phi", 1.0) == horizon
    assert doc.horizon("phi") == horizon          # seconds = samples at dt = 1
    assert doc.info("phi").history == history
    # at dt = 0.5 the sample counts double, the seconds stay
    assert doc.horizon("phi", 0.5) == 2 * horizon
    assert doc.info("phi").horizon == horizon


def test_trace_exactly_as_long_as_the_horizon_is_accepted():
    doc = stlc.loads("signal x\nspec phi = always[0, 0.3] (x > 0)\n")
    doc.robustness("phi", {"x": [1.0] * 4}, 0.1)                  # 3 samples of horizon + the current one
    with pytest.raises(stlc.TraceError) as exc:
        doc.robustness("phi", {"x": [1.0] * 3}, 0.1)
    assert exc.value.codes == ["E403"]


def test_params_move_the_horizon():
    doc = stlc.loads("signal x\nparam w = 1\nspec phi = always[0, w] (x > 0)\n")
    assert doc.horizon("phi", 0.1) == 10
    assert doc.with_params(w=2.5).horizon("phi", 0.1) == 25


def test_api_params_override_terms_not_bounds():
    doc = stlc.loads("signal x\nparam c = 0\nspec phi = always[0, 1] (x > c)\n")
    x = [1.0, -2.0, 3.0]
    # c = 0.5 in the term: min over [k, k+1] of x - 0.5 = [-2.5, -2.5, 2.5]
    np.testing.assert_allclose(doc.robustness("phi", {"x": x}, 1.0, params={"c": 0.5}), [-2.5, -2.5, 2.5])
    with pytest.raises(stlc.SpecError) as exc:
        doc.robustness("phi", {"x": x}, 1.0, params={"cc": 0.5})
    assert exc.value.codes == ["E203"]
