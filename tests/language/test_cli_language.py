"""The ``stlc`` command line, through real subprocesses (``python -m stlc``): exit codes 0/1/2, --json,
--signal, --param, --spec, fmt --check, compile --dump, start-up time and light imports."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}


class Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def subprocess_stlc(*args, cwd):
    """A real ``python -m stlc`` process (exit status, streams, no traceback)."""
    proc = subprocess.run([sys.executable, "-m", "stlc", *map(str, args)], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=60)
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    return proc


def stlc(*args, cwd):
    """``stlc.cli.main`` in-process (same code path as the console script; a process costs ~0.5 s on a
    loaded CI machine, so only the tests marked below pay for one)."""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    from stlc import cli

    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with redirect_stdout(out), redirect_stderr(err):
            try:
                rc = cli.main([str(a) for a in args])
            except SystemExit as exc:
                rc = exc.code
    finally:
        os.chdir(old)
    assert "Traceback" not in out.getvalue() + err.getvalue()
    return Result(rc, out.getvalue(), err.getvalue())


SPEC = """\
signal x, y
param lim = 2
spec pos = always[0, 0.2] (x > 0)
spec bounded = always (x < lim)
spec reach = eventually[0, 0.3] (y >= 3)
"""
# x = [1, 2, 3, 1.5, 0.5], y = [0, 1, 2, 3, 4] at dt = 0.1
TRACE = "time,x,y\n0,1,0\n0.1,2,1\n0.2,3,2\n0.3,1.5,3\n0.4,0.5,4\n"


@pytest.fixture
def work(tmp_path):
    (tmp_path / "s.stl").write_text(SPEC)
    (tmp_path / "t.csv").write_text(TRACE)
    return tmp_path


def test_check_satisfied_exit_0(work):
    p = subprocess_stlc("check", "s.stl", "t.csv", "--spec", "pos", cwd=work)
    assert p.returncode == 0, p.stderr
    # pos at t=0: min(x0, x1, x2) = 1
    assert "pos  robustness +1 at t = 0  satisfied" in p.stdout


def test_check_violated_exit_1_and_culprit(work):
    p = subprocess_stlc("check", "s.stl", "t.csv", cwd=work)
    assert p.returncode == 1, p.stderr
    # bounded: min over all k of 2 - x = 2 - 3 = -1 at t = 0.2
    assert "bounded" in p.stdout and "VIOLATED" in p.stdout
    assert "s.stl:4:" in p.stdout and "t = 0.2 s" in p.stdout


def test_check_json(work):
    p = subprocess_stlc("check", "s.stl", "t.csv", "--json", cwd=work)
    assert p.returncode == 1
    report = json.loads(p.stdout)
    results = {r["spec"]: r for r in report["results"]}
    assert set(results) == {"pos", "bounded", "reach"}
    assert results["pos"]["robustness"] == 1.0 and results["pos"]["satisfied"] is True
    assert results["bounded"]["robustness"] == -1.0 and results["bounded"]["satisfied"] is False
    assert results["reach"]["robustness"] == 0.0 and results["reach"]["satisfied"] is True   # y3 - 3
    assert "signal" not in results["pos"]
    assert report["dt"] == pytest.approx(0.1) and report["samples"] == 5


def test_check_json_signal(work):
    p = stlc("check", "s.stl", "t.csv", "--json", "--signal", "--spec", "pos", "--spec", "reach", cwd=work)
    results = {r["spec"]: r for r in json.loads(p.stdout)["results"]}
    assert list(results) == ["pos", "reach"]
    # pos: min over [k, k+2] clipped: [min(1,2,3), min(2,3,1.5), min(3,1.5,.5), min(1.5,.5), .5]
    assert results["pos"]["signal"] == [1.0, 1.5, 0.5, 0.5, 0.5]
    # reach: max over [k, k+3] of y - 3 = [0, 1, 1, 1, 1]
    assert results["reach"]["signal"] == [0.0, 1.0, 1.0, 1.0, 1.0]


def test_json_infinities_are_strings(work):
    (work / "e.stl").write_text("signal x\nspec e = eventually[0.1, 0.1] (x > 0)\n")
    p = stlc("check", "e.stl", "t.csv", "--json", "--signal", cwd=work)
    r = json.loads(p.stdout)["results"][0]
    assert r["signal"][-1] == "-inf"          # empty window at the end of the trace


def test_check_param_override(work):
    p = stlc("check", "s.stl", "t.csv", "--spec", "bounded", "--param", "lim=4", "--json", cwd=work)
    assert p.returncode == 0
    assert json.loads(p.stdout)["results"][0]["robustness"] == 1.0          # 4 - 3


def test_check_error_exit_2_in_a_process(work):
    p = subprocess_stlc("check", "s.stl", "t.csv", "--spec", "nope", cwd=work)
    assert p.returncode == 2 and "error[E230]" in p.stderr and p.stdout == ""


def test_check_errors_exit_2(work):
    for args in [("check", "s.stl", "nope.csv"), ("check", "nope.stl", "t.csv"),
                 ("check", "s.stl", "t.csv", "--spec", "nope"), ("check", "s.stl", "t.csv", "--param", "nope=1"),
                 ("check", "s.stl", "t.csv", "--param", "lim"), ("check", "s.stl"), ("frobnicate",),
                 ("compile", "s.stl"), ("compile", "s.stl", "--dt", "0.15")]:
        p = stlc(*args, cwd=work)
        assert p.returncode == 2, (args, p.stdout, p.stderr)
        assert p.stderr.strip(), args


def test_check_file_without_specs_is_an_error_not_a_traceback(work):
    # Bug B1: max() of an empty sequence.
    (work / "n.stl").write_text("signal x\n")
    for extra in ((), ("--json",)):
        p = stlc("check", "n.stl", "t.csv", *extra, cwd=work)
        assert p.returncode == 2, (p.stdout, p.stderr)
        assert "error[E230]" in p.stderr


def test_compile_output(work):
    p = stlc("compile", "s.stl", "--dt", "0.1", "--spec", "pos", cwd=work)
    assert p.returncode == 0
    assert p.stdout == ("spec pos = always[0, 0.2] (x >= 0)\n  signals: x\n  params:  (none)\n"
                        "  horizon: 0.2 s = 2 samples at dt = 0.1 s\n")


def test_compile_dumps(work):
    p = stlc("compile", "s.stl", "--dt", "0.1", "--dump", "horizon", cwd=work)
    assert p.returncode == 0
    assert p.stdout == "pos: 0.2 s, 2 samples\nbounded: inf s, inf samples\nreach: 0.3 s, 3 samples\n"
    p = stlc("compile", "s.stl", "--dt", "0.1", "--dump", "core", "--spec", "bounded", cwd=work)
    assert p.stdout == "spec bounded = always (lim >= x)\n"
    p = stlc("compile", "s.stl", "--dt", "0.1", "--dump", "ir", "--spec", "pos", cwd=work)
    assert p.stdout.startswith("pos: Always(") and "interval=Interval(lo=0, hi=2)" in p.stdout
    p = stlc("compile", "s.stl", "--dt", "0.1", "--dump", "nonsense", cwd=work)
    assert p.returncode == 2


def test_fmt_check_and_in_place(work):
    (work / "u.stl").write_text("signal x\nspec a=G[0,1]x>0\n")
    p = subprocess_stlc("fmt", "--check", "u.stl", cwd=work)
    assert p.returncode == 1 and "u.stl" in p.stdout
    p = stlc("fmt", "u.stl", cwd=work)
    assert p.returncode == 0 and p.stdout == "signal x\nspec a = always[0, 1] (x > 0)\n"
    p = stlc("fmt", "-i", "u.stl", cwd=work)
    assert p.returncode == 0 and (work / "u.stl").read_text() == "signal x\nspec a = always[0, 1] (x > 0)\n"
    p = stlc("fmt", "--check", "u.stl", cwd=work)
    assert p.returncode == 0
    (work / "bad.stl").write_text("signal x\nspec a = G[0,1 x>0\n")
    p = stlc("fmt", "bad.stl", cwd=work)
    assert p.returncode == 2 and "error[E101]" in p.stderr


def test_shipped_specs_are_canonically_formatted():
    files = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "specs").glob("*.stl"))
    p = stlc("fmt", "--check", *files, cwd=ROOT)
    assert p.returncode == 0, p.stdout


def test_embedded_example_runs():
    p = subprocess_stlc("check", "specs/reach_avoid.stl", "examples/reach_avoid.csv", cwd=ROOT)
    assert p.returncode in (0, 1), p.stderr
    assert "robustness" in p.stdout


def test_help_starts_fast_and_imports_nothing_heavy():
    walls = []
    for _ in range(3):  # best of three: the CI machine is shared
        start = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "stlc", "--help"], capture_output=True, text=True, env=ENV)
        walls.append(time.perf_counter() - start)
    wall = min(walls)
    assert p.returncode == 0 and "check" in p.stdout and "compile" in p.stdout and "fmt" in p.stdout
    assert wall < 1.0, f"stlc --help took {wall:.2f} s"
    probe = ("import sys, stlc.cli; stlc.cli.build_parser(); "
             "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'lark', 'rtamt', 'casadi', 'cvxpy', "
             "'torch', 'scipy', 'mujoco', 'jax', 'matplotlib'}); print(','.join(heavy))")
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=ENV)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "", f"importing stlc.cli imports {p.stdout.strip()}"


def test_version():
    p = stlc("--version", cwd=ROOT)
    assert p.returncode == 0 and p.stdout.startswith("stlc ")


def test_no_command_prints_help_and_exits_2():
    p = stlc(cwd=ROOT)
    assert p.returncode == 2 and "usage" in p.stdout.lower()


def test_zero_robustness_is_not_printed_as_negative_zero(work):
    # B16: -|0| and -(0) gave "-0" in the report.
    (work / "z.stl").write_text("signal x\nspec a = x > 0 iff x > 0\nspec b = not (x >= 1)\n")
    (work / "z.csv").write_text("time,x\n0,1\n0.1,1\n")
    p = stlc("check", "z.stl", "z.csv", cwd=work)
    assert "-0 " not in p.stdout and "-0)" not in p.stdout, p.stdout
    p = stlc("check", "z.stl", "z.csv", "--json", "--signal", cwd=work)
    assert "-0.0" not in p.stdout, p.stdout


def test_culprit_text_shows_bounds_in_seconds(work):
    # B17: Culprit.describe printed the discretised node without dt: "once[1, 2]" for once[0.1, 0.2].
    (work / "p.stl").write_text("signal x\nspec a = once[0.1, 0.2] (x > 0)\n")
    p = stlc("check", "p.stl", "t.csv", "--json", cwd=work)
    culprit = json.loads(p.stdout)["results"][0]["culprit"]
    assert culprit["formula"] == "once[0.1, 0.2] (x >= 0)"
    assert culprit["text"].startswith("once[0.1, 0.2] (x >= 0)"), culprit["text"]


def test_culprit_of_an_empty_past_window(work):
    # B18: a past window is empty because the trace has not started, not because it ends.
    (work / "p.stl").write_text("signal x\nspec a = once[0.1, 0.2] (x > 0)\n")
    p = stlc("check", "p.stl", "t.csv", cwd=work)
    assert p.returncode == 1
    assert "the trace ends" not in p.stdout, p.stdout


def test_one_row_trace_reports_too_short_not_e304(work):
    # B23: a one-row trace has no period; the invented dt = 1 s gave a confusing E304.
    (work / "one.stl").write_text("signal x\nspec a = always[0, 0.5] (x > 0)\nspec b = x > 0\n")
    (work / "one.csv").write_text("time,x\n0,1\n")
    p = stlc("check", "one.stl", "one.csv", "--spec", "b", cwd=work)
    assert p.returncode == 0
    p = stlc("check", "one.stl", "one.csv", "--spec", "a", cwd=work)
    assert p.returncode == 2 and "E304" not in p.stderr and "E403" in p.stderr, p.stderr
