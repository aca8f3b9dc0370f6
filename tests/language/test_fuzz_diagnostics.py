"""Mutated spec files: loading one either works or raises SpecError whose rendering is clean (a located
GCC-style message, no lark terminal name, no traceback) -- never another exception."""

import re
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stlc
from test_golden import LARK_LEAKS

ROOT = Path(__file__).resolve().parents[2]
SOURCES = [(ROOT / "specs" / "reach_avoid.stl").read_text(), (ROOT / "specs" / "common.stl").read_text(),
           *(p.read_text() for p in sorted((Path(__file__).parent / "fixtures").glob("*.stl")))]
PIECES = ["(", ")", "[", "]", ",", "=", "-", "+", "*", "/", "^", "<", ">=", "&&", "->", "==", "!", "**", "and",
          "or", "not", "always", "until", "since", "inf", "0", "1.5", "x", "spec", "def", "param", "signal", "\"",
          "#", "\n", " ", "@", "$", "1e999", "true", "iff"]


@st.composite
def mutated(draw):
    text = draw(st.sampled_from(SOURCES))
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(["insert", "delete", "replace"]))
        if kind == "insert":
            text = text[:i] + draw(st.sampled_from(PIECES)) + text[i:]
        elif kind == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 4)):]
        else:
            text = text[:i] + draw(st.sampled_from(PIECES)) + text[i + draw(st.integers(1, 3)):]
    return text


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_specs_fail_cleanly(text):
    try:
        doc = stlc.loads(text, str(ROOT / "specs" / "mutated.stl"))
    except stlc.SpecError as exc:
        rendered = exc.render()
        assert exc.diagnostics and rendered.strip()
        assert "Traceback" not in rendered
        leak = LARK_LEAKS.search(rendered)
        assert leak is None, rendered
        for d in exc.diagnostics:
            assert re.fullmatch(r"E\d{3}", d.code)
        return
    # It loaded: every spec must compile and evaluate (or fail with a located StlcError).
    n = 200
    signals = {s: np.linspace(-1, 6, n) for s in doc.signals}
    for name in doc.specs:
        try:
            doc.robustness(name, signals, 0.1)
        except stlc.StlcError as exc:
            assert LARK_LEAKS.search(exc.render()) is None
