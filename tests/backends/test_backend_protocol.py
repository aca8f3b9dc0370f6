"""The backend protocol (:mod:`stlc.backend`): ``accepts`` refuses a declared-unsupported node before
anything is validated or lowered, every core node class is lowered (or declared unsupported) by every
registered backend, and the one signal validation gives one set of messages whatever the backend."""

from __future__ import annotations

import math

import numpy as np
import pytest

import stlc
from stlc import ir
from stlc.backend import REGISTRY, NumpyBackend, get_backend, robustness
from stlc.diagnostics import BackendError, StlcError, TraceError

INF = math.inf
BACKENDS = REGISTRY.names()    # numpy and every installed entry point
HEADER = "signal x, y\nparam p = 1.5\n"
X = [1.0, -2.0, 3.0, 0.5]
Y = [0.5, 2.0, -1.0, 1.0]
# Only in the surface language: the elaborator rewrites them into core nodes.
SURFACE_ONLY = {"Name", "Compare", "Implies", "WeakUntil"}

# One formula per core node class, and its robustness on (X, Y) with p = 1.5, worked by hand.
SAMPLES = {
    "Const": ("x >= 2", [-1.0, -4.0, 1.0, -1.5]),
    "SignalRef": ("x > 0", X),
    "ParamRef": ("x < p", [0.5, 3.5, -1.5, 1.0]),                          # p - x
    "Neg": ("-x > 0", [-1.0, 2.0, -3.0, -0.5]),
    "BinOp": ("2 * x - y > 0", [1.5, -6.0, 7.0, 0.0]),
    "Pow": ("x > p ^ 2", [-1.25, -4.25, 0.75, -1.75]),                     # x - 2.25
    "Call": ("x < max(p, 2)", [1.0, 4.0, -1.0, 1.5]),                      # 2 - x
    "BoolConst": ("true", [INF] * 4),
    "Predicate": ("y > 0", Y),
    "Not": ("not (x > 0)", [-1.0, 2.0, -3.0, -0.5]),
    "And": ("x > 0 and y > 0", [0.5, -2.0, -1.0, 0.5]),
    "Or": ("x > 0 or y > 0", [1.0, 2.0, 3.0, 1.0]),
    "Iff": ("(x > 0) iff (y > 0)", [-0.5, -4.0, -4.0, -0.5]),              # -|x - y|
    "Always": ("always[0, 1] (x > 0)", [-2.0, -2.0, 0.5, 0.5]),            # the window clipped at the end
    "Eventually": ("eventually[0, 1] (x > 0)", [1.0, 3.0, 3.0, 0.5]),
    "Historically": ("historically[0, 1] (x > 0)", [1.0, -2.0, -2.0, 0.5]),
    "Once": ("once[0, 1] (x > 0)", [1.0, 1.0, 3.0, 3.0]),
    # k = 0: max(y0, min(y1, x0), min(y2, x0, x1)) = max(0.5, 1, -2) = 1; k = 2: max(-1, min(1, 3)) = 1
    "Until": ("(x > 0) until[0, 2] (y > 0)", [1.0, 2.0, 1.0, 1.0]),
    # k = 3: max(y3, min(y2, x3), min(y1, x2, x3)) = max(1, -1, 0.5) = 1
    "Since": ("(x > 0) since[0, 2] (y > 0)", [0.5, 2.0, 2.0, 1.0]),
}


def core_classes() -> set[str]:
    def below(cls):
        for sub in cls.__subclasses__():
            yield sub
            yield from below(sub)
    return {c.__name__ for base in (ir.Term, ir.Formula) for c in below(base)
            if "__dataclass_fields__" in c.__dict__} - SURFACE_ONLY


def trace():
    return {"x": np.array(X), "y": np.array(Y)}


def node_of(doc, name, cls):
    return next(n for n in doc.compiled(name, 1.0).nodes if type(n).__name__ == cls)


def test_the_samples_cover_every_core_node_class():
    assert set(SAMPLES) == core_classes(), "add a sample (formula, hand values) for each new core node class"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("cls", sorted(SAMPLES))
def test_every_core_node_is_lowered_or_declared_unsupported(backend, cls):
    chosen = get_backend(backend)
    body, expected = SAMPLES[cls]
    doc = stlc.loads(f"{HEADER}spec s = {body}\n")
    node = node_of(doc, "s", cls)   # StopIteration if the sample lost its node to a rewrite
    if cls in chosen.unsupported:
        with pytest.raises(BackendError) as err:
            robustness(chosen, doc, "s", trace(), 1.0, check_horizon=False)
        assert err.value.codes == ["E510"] and err.value.diagnostics[0].span == node.span
        return
    rho = np.asarray(robustness(chosen, doc, "s", trace(), 1.0, check_horizon=False), dtype=float).reshape(-1)
    np.testing.assert_allclose(rho, expected, rtol=0, atol=1e-7)


class Refusing(NumpyBackend):
    """The numpy monitor, declaring ``until`` and ``^`` unsupported; it must never be asked to lower."""

    name = "refusing"
    unsupported = {"Until": "no until here", "Pow": "no powers here"}
    lowered = 0

    def lower(self, *args, **kwargs):
        type(self).lowered += 1
        return super().lower(*args, **kwargs)


SPEC = HEADER + """spec nested = always[0, 2] ((x >= 0) until[0, 1] ((y >= 0) until[0, 1] (x >= 1)))
spec power = always[0, 1] (x >= 0 and y >= (x - 1) ^ 2)
spec fine = always[0, 1] (x > 0)
"""


@pytest.fixture
def refusing(monkeypatch):
    backend = Refusing()
    monkeypatch.setattr(Refusing, "lowered", 0)
    monkeypatch.setitem(REGISTRY.loaded, "refusing", backend)
    return backend


@pytest.mark.parametrize("name,cls,text", [("nested", "Until", "(y >= 0) until[0, 1] (x >= 1)"),
                                           ("power", "Pow", "(x - 1) ^ 2")])
def test_unsupported_is_refused_up_front_at_the_smallest_node(refusing, name, cls, text):
    doc = stlc.loads(SPEC, "<spec>")
    lines = SPEC.splitlines()
    row = next(i for i, s in enumerate(lines) if s.startswith(f"spec {name} "))
    for call in (lambda: robustness(refusing, doc, name, {}, 1.0),           # no signals at all: not validated
                 lambda: doc.robustness(name, trace(), 1.0, backend="refusing")):
        with pytest.raises(BackendError) as err:
            call()
        (d,) = err.value.diagnostics
        assert d.code == "E510" and f"cannot express '{text}'" in d.message
        assert d.span == node_of(doc, name, cls).span
        assert (d.span.line, d.span.column) == (row + 1, lines[row].index(text) + 1)
        assert lines[row] in err.value.render()    # rendered with its source line
    assert Refusing.lowered == 0
    rho = robustness(refusing, doc, "fine", trace(), 1.0, check_horizon=False)
    assert Refusing.lowered == 1 and rho.tolist() == [-2.0, -2.0, 0.5, 0.5]


def test_semantics_is_refused_before_validation():
    standard_only = [b for b in BACKENDS if "logsumexp" not in get_backend(b).semantics]
    if not standard_only:
        pytest.skip("every installed backend declares logsumexp")
    doc = stlc.loads(SPEC)
    with pytest.raises(BackendError) as err:
        robustness(standard_only[0], doc, "fine", {"x": "not a signal"}, 1.0, semantics="logsumexp:2")
    assert err.value.codes == ["E505"]


BAD_TRACES = {
    "missing": {"y": Y},
    "nan": {"x": [1.0, float("nan"), 0.0, 0.0], "y": Y},
    "text": {"x": ["a", "b", "c", "d"], "y": Y},
    "lengths": {"x": X, "y": Y[:3]},
    "short": {"x": X[:1], "y": Y[:1]},
}


@pytest.mark.parametrize("case", sorted(BAD_TRACES))
def test_one_validation_one_message_for_every_backend(case):
    doc = stlc.loads(SPEC)
    messages = {}
    for backend in BACKENDS:
        with pytest.raises(TraceError) as err:
            robustness(backend, doc, "fine", BAD_TRACES[case], 1.0)
        messages[backend] = err.value.render()
    assert len(set(messages.values())) == 1, messages
    assert messages["numpy"] == _numpy_message(doc, BAD_TRACES[case])


def _numpy_message(doc, signals, name="fine"):
    with pytest.raises(StlcError) as err:
        doc.robustness(name, signals, 1.0)
    return err.value.render()


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b not in ("numpy", "cvxpy")])
def test_a_nan_result_is_the_numpy_monitors_error(backend):
    # sqrt(x) at x = -2 is NaN: every backend reports what the numpy monitor reports, the term and its time
    doc = stlc.loads("signal x\nspec s = sqrt(x) > 0\n")
    with pytest.raises(TraceError) as err:
        robustness(backend, doc, "s", {"x": np.array(X)}, 1.0)
    assert err.value.codes == ["E402"] and "(-2) at t = 1 s (sample 1)" in err.value.diagnostics[0].message
    assert err.value.render() == _numpy_message(doc, {"x": X}, "s")


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b not in ("numpy", "cvxpy")])
def test_a_nan_the_numpy_monitor_cannot_explain_is_e404(backend):
    doc = stlc.loads("signal x\nextern def f(a)\nspec s = f(x) > 0\n")
    doc.register("f", lambda a: a * float("nan"), backend=backend)   # no numpy implementation to ask
    with pytest.raises(TraceError) as err:
        robustness(backend, doc, "s", {"x": np.array(X)}, 1.0)
    assert err.value.codes == ["E404"] and f"sample 0 (t = 0 s) through the {backend} backend" in str(err.value)
