"""Golden files for the printer (``stlc fmt``, ``stlc compile``) and for every diagnostic code.

Each diagnostic case writes a small malformed input into a temporary folder, runs the CLI in-process
(``stlc.cli.main``, from that folder so paths are relative and stable) and compares the exact
output (file:line:col, caret line, help) with golden/diagnostics/<CODE>-<case>.txt. Every message is
also checked for lark terminal names and tracebacks.
"""

import io
import re
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

import stlc
from stlc import cli
from golden_util import assert_golden

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).parent / "fixtures"
SPEC_FILES = sorted((ROOT / "specs").glob("*.stl"))
FMT_FILES = SPEC_FILES + sorted(FIXTURES.glob("*.stl"))

# Terminal and rule names of stlc/grammar.lark and lark's own exception names. (NAME/NUMBER/STRING are
# only leaks after "expected"/"unexpected": "--param expects NAME=NUMBER" is a metavariable.)
LARK_LEAKS = re.compile(r"\b(RSQB|LSQB|LPAR|RPAR|RBRACK|LBRACK|COMMA|EQUAL|MINUS|PLUS|STAR|SLASH|CIRCUMFLEX|"
                        r"MORETHAN|LESSTHAN|__ANON\w*|_item|iff_expr|implies_expr|or_expr|and_expr|binary_temporal|"
                        r"cmp_op|unary_op|binary_op|UnexpectedToken|UnexpectedCharacters|UnexpectedEOF|Token\()|"
                        r"\$END|<INVALID>|expected[^\n]*\b(NAME|NUMBER|STRING|IFF|IMPLIES|OR|AND|NOT|TRUE|FALSE|INF|"
                        r"ADD|SUB|MUL|DIV|POW)\b")


def run_cli(argv, cwd):
    out, err = io.StringIO(), io.StringIO()
    old = Path.cwd()
    try:
        import os

        os.chdir(cwd)
        with redirect_stdout(out), redirect_stderr(err):
            try:
                rc = cli.main(argv)
            except SystemExit as exc:  # argparse
                rc = exc.code
    finally:
        os.chdir(old)
    return rc, out.getvalue(), err.getvalue()


def check_clean(text):
    assert "Traceback" not in text
    leak = LARK_LEAKS.search(text)
    assert leak is None, f"lark/Python internals leak into a message: {leak.group(0)!r} in\n{text}"
    assert "<string>" not in text, f"a diagnostic names no file (bug B2):\n{text}"


# ------------------------------------------------------------------------------- printer goldens


@pytest.mark.parametrize("path", FMT_FILES, ids=lambda p: p.name)
def test_fmt_golden(path):
    rc, out, err = run_cli(["fmt", path.name], path.parent)
    assert rc == 0 and err == ""
    assert_golden(f"fmt/{path.name}.txt", out)


@pytest.mark.parametrize("path", FMT_FILES, ids=lambda p: p.name)
def test_fmt_is_idempotent_and_preserves_meaning(path, tmp_path):
    from stlc.printer import format_source

    text = path.read_text()
    once = format_source(text, str(path))
    assert format_source(once, str(path)) == once
    # Same declarations, same formulas (spans aside), same comments.
    before, after = stlc.syntax.parse(text, "f"), stlc.syntax.parse(once, "f")
    assert before.items == after.items
    comments = [line[line.index("#"):].rstrip() for line in text.splitlines() if "#" in line]
    for c in comments:
        assert c in once, c


@pytest.mark.parametrize("path", FMT_FILES, ids=lambda p: p.name)
def test_compile_golden(path):
    rc, out, err = run_cli(["compile", path.name, "--dt", "0.1"], path.parent)
    if path.name in ("comments.stl",) or rc == 0:
        assert rc == 0, err
    assert_golden(f"compile/{path.name}.txt", f"exit {rc}\n{out}{err}")


def test_compile_dumps_golden():
    path = ROOT / "specs" / "reach_avoid.stl"
    parts = []
    for dump in ("ir", "core", "horizon"):
        rc, out, err = run_cli(["compile", path.name, "--dt", "0.1", "--dump", dump], path.parent)
        assert rc == 0, err
        parts.append(f"--- --dump {dump}\n{out}")
    assert_golden("compile/reach_avoid.dumps.txt", "".join(parts))


# ------------------------------------------------------------------------------- diagnostics goldens

TRACE = "time,x,y\n" + "".join(f"{k / 10:g},{k % 3 - 1},{k / 10:g}\n" for k in range(11))
OK = "signal x, y\nspec ok = always[0, 0.5] (x > -2)\n"


def case(name, files, argv, codes=None):
    return pytest.param(files, argv, codes or [name.split("-")[0]], id=name)


SPEC = "s.stl"
CHECK = ["check", SPEC, "t.csv"]
COMPILE = ["compile", SPEC, "--dt", "0.1"]

CASES = [
    # ---- E1xx syntax
    case("E101-missing-bracket", {SPEC: "signal x\nspec a = always[0, 1 (x > 0)\n"}, COMPILE),
    case("E101-missing-paren-at-eof", {SPEC: "signal x\nspec a = always[0, 1] (x > 0\n"}, COMPILE),
    case("E202-keyword-as-name", {SPEC: "signal always\n"}, COMPILE),
    case("E101-missing-equals", {SPEC: "signal x\nspec a always (x > 0)\n"}, COMPILE),
    case("E101-unexpected-character", {SPEC: "signal x\nspec a = x > 0 @ 1\n"}, COMPILE),
    case("E101-empty-interval-bound", {SPEC: "signal x\nspec a = always[, 1] (x > 0)\n"}, COMPILE),
    case("E101-unterminated-string", {SPEC: 'import "common.stl\nsignal x\n'}, COMPILE),
    case("E101-two-comparisons", {SPEC: "signal x\nspec a = 0 < x < 1\n"}, COMPILE),
    case("E102-and-and", {SPEC: "signal x, y\nspec a = x > 0 && y > 0\n"}, COMPILE),
    case("E102-or-or", {SPEC: "signal x, y\nspec a = x > 0 || y > 0\n"}, COMPILE),
    case("E102-arrow", {SPEC: "signal x, y\nspec a = x > 0 -> y > 0\n"}, COMPILE),
    case("E102-equality", {SPEC: "signal x\nspec a = always (x == 0)\n"}, COMPILE),
    case("E102-not-equal", {SPEC: "signal x\nspec a = x != 0\n"}, COMPILE),
    case("E102-bang", {SPEC: "signal x\nspec a = !(x > 0)\n"}, COMPILE),
    case("E102-double-star", {SPEC: "signal x\nspec a = x ** 2 > 0\n"}, COMPILE),
    # ---- E2xx names, imports, types
    case("E201-did-you-mean", {SPEC: "signal com_z, com_x\nspec a = always (com_zz >= 0.8)\n"}, COMPILE),
    case("E201-unknown-function", {SPEC: "signal x\nspec a = abss(x) > 0\n"}, COMPILE),
    case("E201-no-signals-declared", {SPEC: "spec a = x > 0\n"}, COMPILE),
    case("E203-unknown-param-override", {SPEC: "signal x\nparam lim = 1\nspec a = x < lim\n"},
         [*COMPILE, "--param", "limit=2"]),
    case("E204-duplicate", {SPEC: "signal x\nparam x = 1\nspec a = x > 0\n"}, COMPILE),
    case("E204-duplicate-across-import", {SPEC: 'import "lib.stl"\nsignal x\nspec a = x > 0\n',
                                          "lib.stl": "signal x\n"}, COMPILE),
    case("E205-builtin-arity", {SPEC: "signal x\nspec a = abs(x, x) > 0\n"}, COMPILE),
    case("E205-macro-arity", {SPEC: "signal x\ndef in_box(a, lo, hi) = a >= lo and a <= hi\nspec a = in_box(x, 1)\n"},
         COMPILE),
    case("E206-def-called", {SPEC: "signal x\ndef m = x - 1\nspec a = m(x) > 0\n"}, COMPILE),
    case("E206-signal-called", {SPEC: "signal x\nspec a = x(1) > 0\n"}, COMPILE),
    case("E207-macro-without-arguments", {SPEC: "signal x\ndef pos(a) = a > 0\nspec a = always pos\n"}, COMPILE),
    case("E208-param-cycle", {SPEC: "signal x\nparam p = q + 1\nparam q = 2 * p\nspec a = x > p\n"}, COMPILE),
    case("E209-def-cycle", {SPEC: "signal x\ndef a = b + 1\ndef b = a * 2\nspec s = a > 0\n"}, COMPILE),
    case("E209-self-recursive-macro", {SPEC: "signal x\ndef f(a) = f(a) > 0\nspec s = f(x)\n"}, COMPILE),
    case("E210-term-as-formula", {SPEC: "signal x\nspec a = always (x + 1)\n"}, COMPILE),
    case("E211-formula-as-term", {SPEC: "signal x\nspec a = (x > 0) + 1 > 0\n"}, COMPILE),
    case("E212-fractional-exponent", {SPEC: "signal x\nspec a = x ^ 0.5 > 0\n"}, COMPILE),
    case("E212-signal-exponent", {SPEC: "signal x\nspec a = 2 ^ x > 0\n"}, COMPILE, ["E302"]),
    case("E213-division-by-zero", {SPEC: "signal x\nparam p = 1 / 0\nspec a = x > p\n"}, COMPILE),
    case("E213-bound-sqrt-negative", {SPEC: "signal x\nspec a = always[0, sqrt(0 - 1)] (x > 0)\n"}, COMPILE),
    case("E220-import-cycle", {SPEC: 'import "b.stl"\nsignal x\nspec a = x > 0\n', "b.stl": 'import "s.stl"\n'},
         COMPILE),
    case("E102-in-imported-file", {SPEC: 'import "lib/a.stl"\nsignal x\nspec s = pos(x)\n',
                                   "lib/a.stl": "def pos(v) = v > 0 &&\n"}, COMPILE),
    case("E201-in-macro-from-import", {SPEC: 'import "lib/a.stl"\nsignal x\nspec s = pos(x)\n',
                                       "lib/a.stl": "def pos(v) = v > zz\n"}, COMPILE),
    case("E221-missing-import", {SPEC: 'import "nope.stl"\nsignal x\nspec a = x > 0\n'}, COMPILE),
    case("E221-missing-spec-file", {}, ["compile", "missing.stl", "--dt", "0.1"]),
    case("E230-unknown-spec", {SPEC: OK, "t.csv": TRACE}, [*CHECK, "--spec", "okk"]),
    case("E230-no-spec-in-file", {SPEC: "signal x\n", "t.csv": TRACE}, CHECK),
    case("E240-bad-param-syntax", {SPEC: OK}, [*COMPILE, "--param", "lim"]),
    case("E241-bad-semantics", {SPEC: OK, "t.csv": TRACE}, [*CHECK, "--semantics", "fuzzy"]),
    # ---- E3xx time
    case("E301-empty-interval", {SPEC: "signal com_z\nspec a = always[1.0, 0.5] (com_z >= 0.8)\n"}, COMPILE),
    case("E302-bound-depends-on-signal", {SPEC: "signal x\nspec a = always[0, x] (x > 0)\n"}, COMPILE),
    case("E302-param-depends-on-signal", {SPEC: "signal x\nparam p = x + 1\nspec a = x > p\n"}, COMPILE),
    case("E303-negative-bound", {SPEC: "signal x\nspec a = always[-1, 0] (x > 0)\n"}, COMPILE),
    case("E303-negative-param-bound", {SPEC: "signal x\nparam w = 1\nspec a = eventually[0, w] (x > 0)\n"},
         [*COMPILE, "--param", "w=-2"]),
    case("E303-infinite-lower-bound", {SPEC: "signal x\nspec a = always[inf, inf] (x > 0)\n"}, COMPILE),
    case("E304-not-a-multiple", {SPEC: "signal x\nspec a = always[0, 0.15] (x > 0)\n"}, COMPILE),
    case("E304-trace-period", {SPEC: "signal x, y\nspec a = always[0, 0.25] (x > -2)\n", "t.csv": TRACE}, CHECK),
    case("E305-zero-dt", {SPEC: OK}, ["compile", SPEC, "--dt", "0"]),
    case("E305-nan-dt", {SPEC: OK}, ["compile", SPEC, "--dt", "nan"]),
    # ---- E4xx traces
    case("E402-nan-term", {SPEC: "signal x, y\nspec a = sqrt(x) > 0\n", "t.csv": TRACE}, CHECK),
    case("E403-trace-too-short", {SPEC: "signal x, y\nspec a = always[0, 2] (x > -2)\n", "t.csv": TRACE}, CHECK),
    case("E410-missing-signal", {SPEC: "signal x, z\nspec a = x > 0 and z > 0\n", "t.csv": TRACE}, CHECK),
    case("E410-did-you-mean", {SPEC: "signal xx\nspec a = xx > 0\n", "t.csv": TRACE}, CHECK),
    case("E412-nan-in-csv", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,nan,1\n0.2,1,1\n"}, CHECK),
    case("E412-inf-in-csv", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,-inf,1\n0.2,1,1\n"}, CHECK),
    # a NaN in a column the spec does not read cannot change the verdict: no error (here E403 remains)
    case("E403-nan-in-unread-column", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,1,nan\n0.2,1,1\n"}, CHECK),
    case("E414-header-only", {SPEC: OK, "t.csv": "time,x,y\n"}, CHECK),
    case("E414-empty-file", {SPEC: OK, "t.csv": ""}, CHECK),
    case("E420-missing-trace", {SPEC: OK}, ["check", SPEC, "nope.csv"]),
    case("E421-non-numeric", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,1,  abc\n0.2,1,1\n"}, CHECK),
    case("E421-empty-field", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,,1\n0.2,1,1\n"}, CHECK),
    case("E422-non-uniform", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,1,1\n0.2,1,1\n0.35,1,1\n0.4,1,1\n"}, CHECK),
    case("E422-bad-last-step", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,1,1\n0.2,1,1\n0.4,1,1\n"}, CHECK),
    case("E422-repeated-time", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,1,1\n0.1,1,1\n0.2,1,1\n0.3,1,1\n"}, CHECK),
    case("E422-decreasing", {SPEC: OK, "t.csv": "time,x,y\n0.2,1,1\n0.1,1,1\n0,1,1\n"}, CHECK),
    case("E423-no-time-column", {SPEC: OK, "t.csv": "t,x,y\n0,1,1\n0.1,1,1\n"}, CHECK),
    case("E424-duplicate-column", {SPEC: OK, "t.csv": "time,x,y,x\n0,1,1,1\n0.1,1,1,1\n"}, CHECK),
    case("E425-ragged-row", {SPEC: OK, "t.csv": "time,x,y\n0,1,1\n0.1,1\n0.2,1,1\n"}, CHECK),
]


@pytest.mark.parametrize("files,argv,codes", CASES)
def test_diagnostic_golden(files, argv, codes, tmp_path, request):
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    rc, out, err = run_cli(argv, tmp_path)
    name = request.node.callspec.id
    assert rc == 2, (out, err)
    found = re.findall(r"error\[(E\d+)\]", err)
    assert found and set(found) <= set(codes), (codes, err)
    check_clean(err)
    # GCC style: 'file:line:col: error[Ennn]: message' (or 'file: error[...]' without a position).
    for line in err.splitlines():
        if "error[" in line:
            assert re.match(r"^[^\s:][^:]*(:\d+:\d+)?: error\[E\d{3}\]: \S", line), line
    assert_golden(f"diagnostics/{name}.txt", f"$ stlc {' '.join(argv)}\nexit {rc}\n{out}{err}")


def _npz(tmp_path, **arrays):
    path = tmp_path / "t.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("name,arrays,code", [
    ("E412-npz-nan", {"time": np.arange(3) * 0.1, "x": np.array([1, np.nan, 1.0]), "y": np.ones(3)}, "E412"),
    ("E421-npz-2d", {"time": np.arange(3) * 0.1, "x": np.ones((3, 2)), "y": np.ones(3)}, "E421"),
    ("E423-npz-no-time", {"x": np.ones(3), "y": np.ones(3)}, "E423"),
])
def test_npz_diagnostics(name, arrays, code, tmp_path):
    (tmp_path / SPEC).write_text(OK)
    _npz(tmp_path, **arrays)
    rc, out, err = run_cli(["check", SPEC, "t.npz"], tmp_path)
    assert rc == 2 and f"error[{code}]" in err, err
    check_clean(err)
    assert_golden(f"diagnostics/{name}.txt", f"exit {rc}\n{err}")


def test_npz_corrupt_is_E420(tmp_path):
    (tmp_path / SPEC).write_text(OK)
    (tmp_path / "t.npz").write_bytes(b"not a zip file")
    rc, out, err = run_cli(["check", SPEC, "t.npz"], tmp_path)
    assert rc == 2 and "error[E420]" in err
    check_clean(err)


@pytest.mark.parametrize("name,signals,code", [
    ("E410-api-missing", {"y": [1.0, 2.0]}, "E410"),
    ("E411-api-3d", {"x": [[[1.0, 2.0]]], "y": [1.0, 2.0]}, "E411"),  # (B, N) is a batch; 3-D is nothing
    ("E411-api-non-numeric", {"x": ["a", "b"], "y": [1.0, 2.0]}, "E411"),
    ("E412-api-nan", {"x": [1.0, float("nan")], "y": [1.0, 2.0]}, "E412"),
    ("E413-api-lengths", {"x": [1.0, 2.0, 3.0], "y": [1.0, 2.0]}, "E413"),
    ("E414-api-empty", {"x": [], "y": []}, "E414"),
])
def test_api_trace_diagnostics(name, signals, code):
    doc = stlc.loads("signal x, y\nspec a = x > 0 and y > 0\n", "api.stl")
    with pytest.raises(stlc.TraceError) as exc:
        doc.robustness("a", signals, dt=0.1)
    assert exc.value.codes[0] == code
    text = exc.value.render()
    check_clean(text)
    assert_golden(f"diagnostics/{name}.txt", text + "\n")


def test_every_error_code_in_the_brief_has_a_case():
    have = {p.id.split("-")[0] for p in CASES} | {"E411", "E413", "E414"}
    brief = {"E101", "E102", "E201", "E202", "E204", "E205", "E206", "E207", "E208", "E209", "E210", "E211", "E212",
             "E213", "E220", "E221", "E230", "E301", "E302", "E303", "E304", "E305", "E403", "E410", "E412",
             "E413", "E414", "E420", "E421", "E422", "E423", "E424", "E425"}
    assert brief <= have, sorted(brief - have)


def test_all_errors_are_collected_at_once(tmp_path):
    (tmp_path / SPEC).write_text("signal x\nspec a = always[1, 0] (xx > 0)\nspec b = x + 1\nspec c = x ^ 0.5 > 0\n")
    rc, out, err = run_cli(COMPILE, tmp_path)
    assert rc == 2
    assert re.findall(r"error\[(E\d+)\]", err) == ["E301", "E201", "E210", "E212"], err


def test_spec_error_carries_diagnostics():
    with pytest.raises(stlc.SpecError) as exc:
        stlc.loads("signal speed\nspec a = always[0, 1] (sped > 0)\n", "inline.stl")
    (d,) = exc.value.diagnostics
    assert (d.code, d.span.file, d.span.line, d.span.column) == ("E201", "inline.stl", 2, 24)
    assert d.help == "did you mean 'speed'?"


@pytest.mark.parametrize("src", ["signal always\nspec a = true\n", "signal x\nparam until = 1\nspec a = x > 0\n",
                                 "signal x\ndef G = x\nspec a = x > 0\n", "signal x\nspec always = x > 0\n"])
def test_keywords_cannot_be_declared(src):
    # Bug B5: a keyword declared as a name could never be referenced.
    with pytest.raises(stlc.SpecError):
        stlc.loads(src)


def test_recursive_macro_reports_one_note(tmp_path):
    # Bug B8: one note per level of the 32-deep expansion.
    (tmp_path / SPEC).write_text("signal x\ndef f(a) = f(a) > 0\nspec s = f(x)\n")
    rc, out, err = run_cli(COMPILE, tmp_path)
    assert rc == 2 and "error[E209]" in err
    assert err.count("note:") <= 2, err


def test_non_uniform_time_blames_the_wrong_step(tmp_path):
    # Bug B9: the period was the mean step (0.4 / 3), so the first, correct, step was blamed.
    (tmp_path / SPEC).write_text(OK)
    (tmp_path / "t.csv").write_text("time,x,y\n0,1,1\n0.1,1,1\n0.2,1,1\n0.4,1,1\n")
    rc, out, err = run_cli(CHECK, tmp_path)
    assert rc == 2 and "error[E422]" in err
    assert err.startswith("t.csv:5:"), err                   # the row t = 0.4 ends the bad step
    assert "0.2 to t = 0.4" in err and "period is 0.1 s" in err, err


def test_param_cycle_reported_once(tmp_path):
    # Bug B10: one cycle, two diagnostics, neither naming the cycle.
    (tmp_path / SPEC).write_text("signal x\nparam p = q + 1\nparam q = 2 * p\nspec a = x > p\n")
    rc, out, err = run_cli(COMPILE, tmp_path)
    assert rc == 2
    assert err.count("error[E208]") == 1, err
    assert "p -> q -> p" in err or "q -> p -> q" in err, err


def test_caret_underlines_the_whole_offending_token(tmp_path):
    (tmp_path / SPEC).write_text("signal x\nspec a = always[1.0, 0.5] (x > 0)\n")
    rc, out, err = run_cli(COMPILE, tmp_path)
    lines = err.splitlines()
    assert lines[0] == "s.stl:2:16: error[E301]: empty interval [1, 0.5]: the lower bound exceeds the upper bound"
    assert lines[1] == "    spec a = always[1.0, 0.5] (x > 0)"
    assert lines[2] == "                   ^~~~~~~~~~"
    assert lines[3] == "  help: did you mean [0.5, 1]?"


def test_csv_with_byte_order_mark_is_read(tmp_path):
    # Bug B12: the BOM made the first column '\ufefftime'.
    (tmp_path / SPEC).write_text(OK)
    (tmp_path / "t.csv").write_bytes("\ufefftime,x,y\n0,1,1\n0.1,1,1\n0.2,1,1\n0.3,1,1\n0.4,1,1\n0.5,1,1\n"
                                     .encode("utf-8"))
    rc, out, err = run_cli(CHECK, tmp_path)
    assert rc == 0, err


def test_semicolon_csv_gets_a_hint(tmp_path):
    # B13: say what is wrong with a ';'-separated file.
    (tmp_path / SPEC).write_text(OK)
    (tmp_path / "t.csv").write_text("time;x;y\n0;1;1\n0.1;1;1\n")
    rc, out, err = run_cli(CHECK, tmp_path)
    assert rc == 2 and "error[E423]" in err
    assert "';'" in err or "semicolon" in err, err


def test_fmt_of_empty_file_is_empty(tmp_path):
    # B14: an empty file formatted to "\n", so 'stlc fmt --check' rejected it.
    (tmp_path / "e.stl").write_text("")
    rc, out, err = run_cli(["fmt", "--check", "e.stl"], tmp_path)
    assert rc == 0, out


def test_extern_in_bound_is_not_called_a_signal(tmp_path):
    # B15: "depends on the signal 'f'" for an extern function.
    (tmp_path / SPEC).write_text("signal x\nextern def f(a)\nspec s = always[0, f(1)] (x > 0)\n")
    rc, out, err = run_cli(COMPILE, tmp_path)
    assert rc == 2 and "error[E302]" in err
    assert "signal 'f'" not in err and "extern" in err, err


def test_extern_functions_are_called_on_numpy_arrays():
    doc = stlc.loads("signal x, y\nextern def dist(a, b)\nspec s = always[0, 1] (dist(x, y) > 1)\n", "e.stl")
    with pytest.raises(stlc.SpecError) as exc:
        doc.robustness("s", {"x": [0.0, 3.0, 0.0], "y": [0.0, 4.0, 1.0]}, 1.0)
    assert exc.value.codes == ["E232"]
    doc.register("dist", lambda a, b: np.hypot(a, b))
    # dist - 1 = [-1, 4, 0]; min over [k, k+1]: [-1, 0, 0]
    np.testing.assert_array_equal(doc.robustness("s", {"x": [0.0, 3.0, 0.0], "y": [0.0, 4.0, 1.0]}, 1.0), [-1, 0, 0])
    with pytest.raises(stlc.SpecError) as exc:
        doc.register("dits", abs)
    assert exc.value.codes == ["E231"] and "did you mean 'dist'" in exc.value.render()


@pytest.mark.parametrize("n", [300, 2000])
def test_long_conjunctions_do_not_crash(n, tmp_path):
    # B20: a 300-term 'and' chain hit Python's recursion limit (traceback).
    (tmp_path / SPEC).write_text("signal x\nspec a = " + " and ".join(f"x > {i}" for i in range(n)) + "\n")
    rc, out, err = run_cli(COMPILE, tmp_path)
    assert rc == 0, err[-500:]
    assert out.startswith("spec a = x >= 0 and x >= 1 and")


def test_huge_bound_is_a_diagnostic_not_a_crash(tmp_path):
    # B21: x / dt overflowed to inf and round(inf) raised OverflowError.
    (tmp_path / SPEC).write_text("signal x\nspec a = always[0, 1e307] (x > 0)\n")
    rc, out, err = run_cli(["compile", SPEC, "--dt", "0.01"], tmp_path)
    assert rc in (0, 2), err[-300:]
    if rc == 2:
        assert re.search(r"error\[E3\d\d\]", err), err
        check_clean(err)


@pytest.mark.parametrize("value", ["nan", "-nan"])
def test_nan_param_is_a_diagnostic_not_a_crash(value, tmp_path):
    # B22: a NaN bound reached round(nan) in discretise.
    (tmp_path / SPEC).write_text("signal x, y\nparam w = 0.1\nspec a = always[0, w] (x > -2)\n")
    (tmp_path / "t.csv").write_text(TRACE)
    rc, out, err = run_cli([*CHECK, "--param", f"w={value}"], tmp_path)
    assert rc == 2, (out, err[-300:])
    assert re.search(r"error\[E\d{3}\]", err)
    check_clean(err)
    with pytest.raises(stlc.SpecError):
        stlc.loads("signal x\nparam w = 1\nspec a = always[0, w] (x > 0)\n", params={"w": float("nan")}) \
            .robustness("a", {"x": [1.0] * 20}, 0.1)
