"""What people coming from rtamt try first, how `until` chains parse, and that every diagnostic code
raised anywhere in the sources is listed in docs/language.md's table."""

import re
from pathlib import Path

import numpy as np
import pytest

import stlc
from stlc import ir
from stlc.syntax import parse_formula

ROOT = Path(__file__).resolve().parents[2]


def syntax_error(text: str) -> stlc.SpecError:
    with pytest.raises(stlc.SpecError) as exc:
        stlc.loads("signal x, y\n" + text)
    return exc.value


# ---------------------------------------------------------------- rtamt's [a:b]
@pytest.mark.parametrize("text,hint,column", [
    ("spec s = always[0:5] (x > 0)", "write [0, 5] instead of [0:5]", 18),
    ("spec s = always[0:5](x>0)", "write [0, 5] instead of [0:5]", 18),
    ("spec s = (x > 0) until[0 : 1.5] (y > 0)", "write [0, 1.5] instead of [0 : 1.5]", 26),
    ("spec s = G[:5] x > 0", "write [0, 5] instead of [:5]", 12),
    ("spec s = F[1:inf) x > 0", "write [1, inf] instead of [1:inf)", 13),
])
def test_rtamt_colon_interval_gets_a_hint(text, hint, column):
    err = syntax_error(text)
    d = err.diagnostics[0]
    assert d.code == "E101" and "stlc separates the bounds with a comma" in d.message
    assert hint in d.help and (d.span.line, d.span.column) == (2, column)


def test_a_colon_elsewhere_is_a_plain_unexpected_character():
    d = syntax_error("spec s = x : y").diagnostics[0]
    assert d.code == "E101" and d.message == "unexpected character ':'" and d.help is None


def test_the_hinted_interval_is_valid():
    a = stlc.loads("signal x\nspec s = always[0, 5] (x > 0)")
    assert a.horizon("s") == 5


# ---------------------------------------------------------------- until's associativity
def test_until_is_left_associative():
    f = parse_formula("a until b until c")
    assert isinstance(f, ir.Until) and isinstance(f.lhs, ir.Until)
    assert [n.name for n in (f.lhs.lhs, f.lhs.rhs, f.rhs)] == ["a", "b", "c"]
    g = parse_formula("a since[0, 1] b until c")
    assert isinstance(g, ir.Until) and isinstance(g.lhs, ir.Since)


def test_until_binds_tighter_than_and_looser_than_prefixes():
    f = parse_formula("a and b until c")
    assert isinstance(f, ir.And) and isinstance(f.args[1], ir.Until)
    g = parse_formula("not a until always b")
    assert isinstance(g, ir.Until) and isinstance(g.lhs, ir.Not) and isinstance(g.rhs, ir.Always)


def test_until_chain_values_are_the_left_grouping():
    doc = stlc.loads("signal a, b, c\n"
                     "spec chain = (a > 0) until (b > 0) until (c > 0)\n"
                     "spec left = ((a > 0) until (b > 0)) until (c > 0)\n"
                     "spec right = (a > 0) until ((b > 0) until (c > 0))\n")
    rng = np.random.default_rng(3)
    trace = {s: rng.standard_normal(40) for s in "abc"}
    chain = doc.robustness("chain", trace, 1.0)
    np.testing.assert_array_equal(chain, doc.robustness("left", trace, 1.0))
    assert not np.array_equal(chain, doc.robustness("right", trace, 1.0))


def test_until_chain_matches_rtamt():
    rtamt = pytest.importorskip("rtamt")
    spec = rtamt.StlDiscreteTimeSpecification()
    for s in "abc":
        spec.declare_var(s, "float")
    spec.spec = "(a>0) until[0,3] (b>0) until[0,2] (c>0)"
    spec.parse()
    rng = np.random.default_rng(5)
    n = 12
    trace = {s: rng.standard_normal(n) for s in "abc"}
    theirs = [v for _, v in spec.evaluate({"time": list(range(n)), **{s: list(map(float, v)) for s, v in trace.items()}})]
    doc = stlc.loads("signal a, b, c\nspec s = (a > 0) until[0, 3] (b > 0) until[0, 2] (c > 0)\n")
    np.testing.assert_allclose(doc.robustness("s", trace, 1.0, check_horizon=False), theirs)


# ---------------------------------------------------------------- the diagnostic table
def _codes_in_sources() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for folder in ("stlc", "backends"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for code in re.findall(r"""["'](E\d{3})["']""", path.read_text(encoding="utf-8")):
                out.setdefault(code, set()).add(str(path.relative_to(ROOT)))
    return out


def _codes_in_docs_table() -> set[str]:
    text = (ROOT / "docs" / "language.md").read_text(encoding="utf-8")
    table = text[text.index("| family | what |"):]
    table = table[:table.index("\n\n")]
    return set(re.findall(r"E\d{3}", table))


def test_every_raised_code_is_in_the_docs_table():
    raised = _codes_in_sources()
    documented = _codes_in_docs_table()
    missing = {code: sorted(files) for code, files in raised.items() if code not in documented}
    assert not missing, f"codes raised but not in docs/language.md's diagnostic table: {missing}"
    assert {"E103", "E104", "E202", "E214", "E222", "E404"} <= documented


def test_the_docs_table_lists_no_code_that_is_never_raised():
    stale = _codes_in_docs_table() - set(_codes_in_sources())
    assert not stale, f"docs/language.md lists codes nothing raises: {sorted(stale)}"


def test_loads_is_documented():
    text = (ROOT / "docs" / "language.md").read_text(encoding="utf-8")
    assert "stlc.loads(text" in text and "## Imports" in text
    assert "loads" in (stlc.__doc__ or "") and "imports" in (stlc.loads.__doc__ or "")
