"""Regression tests for the inputs a newcomer feeds ``stlc check`` and ``stlc compile`` first: every one
gets a located diagnostic and exit status 2 (never a traceback, never exit 1, which means "violated"),
or, where the input is legitimate, the right answer."""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "language"))
from test_cli_language import stlc  # noqa: E402  (in-process `stlc.cli.main`, asserts no traceback)

import stlc as stlc_api  # noqa: E402

SPEC = "signal x, y\nspec pos = always[0, 0.2] (x > 0)\n"


def write(tmp, name, content):
    path = tmp / name
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    return path


def error(result, code):
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert f"error[{code}]" in result.stderr, result.stderr
    return result.stderr


# ---------------------------------------------------------------------------- spec files


@pytest.mark.parametrize("command", [["check", "s.stl", "t.csv"], ["fmt", "s.stl"], ["fmt", "--check", "s.stl"],
                                     ["compile", "s.stl", "--dt", "0.1"]])
def test_non_utf8_byte_in_a_comment_is_located(tmp_path, command):
    write(tmp_path, "s.stl", b"signal x\n# caf\xe9\nspec p = x > 0\n")
    write(tmp_path, "t.csv", "time,x\n0,1\n")
    err = error(stlc(*command, cwd=tmp_path), "E104")
    assert err.startswith("s.stl:2:")  # the line of the bad byte


def test_binary_spec_file(tmp_path):
    write(tmp_path, "s.stl", bytes(range(256)) * 4)
    write(tmp_path, "t.csv", "time,x\n0,1\n")
    err = error(stlc("check", "s.stl", "t.csv", cwd=tmp_path), "E104")
    assert "binary" in err and "\x00" not in err


# ---------------------------------------------------------------------------- compile


def test_compile_casadi_huge_horizon_is_refused_not_bad_alloc(tmp_path):
    write(tmp_path, "s.stl", "signal x\nspec p = always[0, 1e12] (x > 0)\n")
    err = error(stlc("compile", "s.stl", "--dt", "0.1", "--backend", "casadi", "-o", "p.casadi", cwd=tmp_path),
                "E504")
    assert "--samples" in err and not (tmp_path / "p.casadi").exists()


def test_compile_to_an_unwritable_path(tmp_path):
    write(tmp_path, "s.stl", SPEC)
    write(tmp_path, "a_file", "")  # root may write anywhere, but not below a file
    err = error(stlc("compile", "s.stl", "--dt", "0.1", "--backend", "casadi", "-o", tmp_path / "a_file" / "p.casadi",
                     cwd=tmp_path), "E704")
    assert "is a file" in err


def test_compile_writes_every_spec_of_the_file(tmp_path):
    import casadi as ca

    write(tmp_path, "s.stl", SPEC + "spec neg = eventually[0, 0.3] (y < 0)\n")
    r = stlc("compile", "s.stl", "--dt", "0.1", "--backend", "casadi", "-o", "spec.casadi", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name, n, column, value in (("pos", 3, 1.0, 1.0), ("neg", 4, -2.0, 2.0)):
        f = ca.Function.load(str(tmp_path / f"spec.{name}.casadi"))
        assert f.name() == name and f.size1_in(0) == n and f.size2_in(0) == 1  # pos reads x, neg reads y
        # x = 1 everywhere: pos = min x = 1; y = -2 everywhere: neg = max(0 - y) = 2
        assert float(f(np.full((n, 1), column), [])[0]) == value
    assert r.stdout.count("wrote") == 2


# ---------------------------------------------------------------------------- shared sub-formulas


def nested(kind: str, levels: int) -> str:
    lines = ["signal x"]
    if kind == "sum":
        lines += ["def d0 = x", *(f"def d{i} = d{i - 1} + d{i - 1}" for i in range(1, levels + 1)),
                  f"spec s = always[0, 1] (d{levels} > 0)"]
    else:
        lines += ["def d0 = x > 0", *(f"def d{i} = d{i - 1} and eventually[0, 0.1] d{i - 1}"
                                      for i in range(1, levels + 1)), f"spec s = d{levels}"]
    return "\n".join(lines) + "\n"


def test_shared_definitions_are_linear_not_exponential():
    from stlc.passes import subformulas

    x = np.array([3.0, 1.0, 2.0, -0.5] + [1.0] * 30)
    doc = stlc_api.loads(nested("sum", 22))
    # d22 = 2^22 x, and always over 11 samples takes the minimum
    assert doc.robustness("s", {"x": x}, 0.1)[0] == 2.0 ** 22 * x[:11].min()
    assert len(subformulas(doc.formula("s"))) < 200           # the shared graph, not 2^22 nodes
    doc = stlc_api.loads(nested("and", 22))
    # min(a, max(a, b)) = a: every level is d0 again
    assert doc.horizon("s") == pytest.approx(2.2)
    assert np.array_equal(doc.robustness("s", {"x": x}, 0.1, check_horizon=False), x)
    _, _, lowering = doc.evaluate("s", {"x": x}, 0.1)
    assert len(lowering.memo) < 200


def test_culprit_of_a_huge_shared_term_is_printed_short(tmp_path):
    write(tmp_path, "s.stl", nested("sum", 22))
    write(tmp_path, "t.csv", "time,x\n" + "".join(f"{k / 10:g},{1 if k != 3 else -1}\n" for k in range(12)))
    r = stlc("check", "s.stl", "t.csv", cwd=tmp_path)
    assert r.returncode == 1 and "at t = 0.3 s" in r.stdout
    assert max(len(line) for line in r.stdout.splitlines()) < 400


# ---------------------------------------------------------------------------- traces


def check(tmp_path, spec, trace, *extra):
    write(tmp_path, "s.stl", spec)
    name = "t.npz" if isinstance(trace, dict) else "t.csv"
    if isinstance(trace, dict):
        np.savez(tmp_path / name, **trace)
    else:
        write(tmp_path, name, trace)
    return stlc("check", "s.stl", name, *extra, cwd=tmp_path)


def test_npz_object_arrays(tmp_path):
    r = check(tmp_path, SPEC, {"time": np.arange(3.0), "x": np.array([1, "a", None], dtype=object)})
    assert "Python objects" in error(r, "E421")


def test_npz_signal_shorter_than_time(tmp_path):
    r = check(tmp_path, SPEC, {"time": np.arange(5) / 10, "x": np.ones(3), "y": np.ones(5)})
    assert "'x' has 3 values but 'time' has 5" in error(r, "E413")


def test_npz_complex_values_are_refused_without_a_warning(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = check(tmp_path, SPEC, {"time": np.arange(3) / 10, "x": np.ones(3) + 1j, "y": np.ones(3)})
    assert "complex" in error(r, "E421")


def test_npz_that_is_not_a_zip(tmp_path):
    write(tmp_path, "s.stl", SPEC)
    write(tmp_path, "t.npz", "time,x\n0,1\n")
    err = error(stlc("check", "s.stl", "t.npz", cwd=tmp_path), "E420")
    assert "not an .npz archive" in err and "pickle" not in err


def test_nan_in_a_column_the_spec_never_reads(tmp_path):
    r = check(tmp_path, SPEC, "time,x,y,note\n0,1,nan,nan\n0.1,2,0,inf\n0.2,3,,1\n".replace(",,", ",nan,"))
    assert r.returncode == 0 and "robustness +1 at t = 0" in r.stdout, r.stderr


def test_nan_in_a_column_the_spec_reads_is_located(tmp_path):
    r = check(tmp_path, SPEC, "time,x,y\n0,1,0\n0.1,nan,0\n0.2,3,0\n")
    assert error(r, "E412").startswith("t.csv:3:5:")


def test_float32_and_jittered_timestamps_are_uniform(tmp_path):
    from stlc.trace import read_trace

    k = np.arange(20000)
    for times in ((k * 0.01).astype(np.float32), k * 0.01 + np.random.default_rng(0).uniform(-1e-7, 1e-7, k.size)):
        path = tmp_path / "t.npz"
        np.savez(path, time=times, x=np.ones(k.size))
        assert read_trace(str(path)).dt == 0.01


def test_a_dropped_sample_is_still_irregular(tmp_path):
    times = "".join(f"{t:g},1,1\n" for t in (0, 0.1, 0.2, 0.4, 0.5, 0.6))
    err = error(check(tmp_path, SPEC, "time,x,y\n" + times), "E422")
    assert err.startswith("t.csv:5:") and "the step from t = 0.2 to t = 0.4 is 0.2 s" in err


def test_culprit_times_are_the_traces_own(tmp_path):
    r = check(tmp_path, SPEC, "time,x,y\n5,1,0\n5.1,-2,0\n5.2,3,0\n", "--json")
    import json

    culprit = json.loads(r.stdout)["results"][0]["culprit"]
    assert culprit["time"] == 5.1 and "at t = 5.1 s" in culprit["text"]


def test_time_is_reserved(tmp_path):
    r = check(tmp_path, "signal time\nspec p = time > 0\n", "time,x\n0,1\n0.1,1\n")
    err = error(r, "E426")
    assert err.startswith("s.stl:1:") and "clock" in err


def test_a_5_mb_field(tmp_path):
    err = error(check(tmp_path, SPEC, "time,x,y\n0,1,0\n0.1," + "9" * 5_000_000 + ",0\n"), "E421")
    assert err.startswith("t.csv:3:") and len(err) < 2000


# ---------------------------------------------------------------------------- numerics


@pytest.mark.parametrize("term", ["1 / x", "x ^ -1"])
def test_division_by_zero_is_an_error_not_satisfied(tmp_path, term):
    r = check(tmp_path, f"signal x\nspec p = always ({term} > -10)\n", "time,x\n2,1\n2.5,0\n3,2\n")
    err = error(r, "E402")
    assert "division by zero at t = 2.5 s (sample 1)" in err and err.startswith("s.stl:2:18:")


# ---------------------------------------------------------------------------- anything at all

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

GOOD_SPEC = b"signal x, y\nparam c = 2\ndef near(a) = abs(a - c) < 1\nspec s = always[0, 0.2] (near(x) or y / x > 0)\n"
GOOD_TRACE = b"time,x,y\n0,1,0\n0.1,2,1\n0.2,3,2\n0.3,1.5,3\n"


def mutated(good: bytes):
    """``good`` with a few bytes replaced, inserted or deleted: inputs near valid ones reach deep."""
    edit = st.tuples(st.sampled_from(["replace", "insert", "delete"]), st.integers(0, len(good)),
                     st.binary(min_size=1, max_size=3))

    def apply(edits):
        out = bytearray(good)
        for kind, at, data in edits:
            at = min(at, len(out))
            if kind == "replace":
                out[at:at + len(data)] = data
            elif kind == "insert":
                out[at:at] = data
            else:
                del out[at:at + len(data)]
        return bytes(out)
    return st.lists(edit, min_size=1, max_size=4).map(apply)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(spec=st.one_of(mutated(GOOD_SPEC), st.just(GOOD_SPEC)), trace=st.one_of(mutated(GOOD_TRACE), st.just(GOOD_TRACE)),
       command=st.sampled_from(["check", "check --json", "check --online", "fmt", "compile"]))
def test_no_input_makes_an_internal_error(tmp_path, spec, trace, command):
    write(tmp_path, "s.stl", spec)
    write(tmp_path, "t.csv", trace)
    args = {"check": ["check", "s.stl", "t.csv"], "check --json": ["check", "s.stl", "t.csv", "--json"],
            "check --online": ["check", "s.stl", "t.csv", "--online"], "fmt": ["fmt", "s.stl"],
            "compile": ["compile", "s.stl", "--dt", "0.1"]}[command]
    r = stlc(*args, cwd=tmp_path)
    assert "internal error" not in r.stderr, r.stderr
    assert r.returncode in (0, 1, 2)
    if r.returncode == 2:
        assert "error" in r.stderr


def test_a_column_the_spec_needs_is_missing(tmp_path):
    err = error(check(tmp_path, SPEC, "time,z,y\n0,1,0\n0.1,2,0\n0.2,3,0\n"), "E410")
    assert "no signal 'x'" in err and "z" in err   # names the trace's columns


def test_the_compiled_spec_is_built_once_with_per_node_horizons():
    doc = stlc_api.loads(nested("and", 22))
    compiled = doc.compiled("s", 0.1)
    assert doc.compiled("s", 0.1) is compiled
    # d_i = d_{i-1} and eventually[0, 1 sample] d_{i-1}: the horizon of d_i is i samples
    assert compiled.horizon == 22 and compiled.history == 0
    assert sorted({h for n, h in compiled.horizon_of.items() if isinstance(n, stlc_api.ir.Formula)}) == list(range(23))
    assert len(compiled.nodes) < 200 and compiled.signals == ("x",)


def test_the_projects_own_specs_are_canonically_formatted():
    root = Path(__file__).resolve().parents[2]
    files = sorted(str(p) for p in (root / "specs").rglob("*.stl"))
    r = stlc("fmt", "--check", *files, cwd=root)
    assert r.returncode == 0 and len(files) >= 9, r.stdout
