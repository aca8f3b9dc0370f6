"""``stlc walk`` / ``stlc sweep`` options: checked before anything runs, one diagnostic (E7xx) and exit 2
for a bad value or an unwritable output; the walk's trace is checkable with ``stlc check``; help for
every option; the plot convention (STL-MPC blue, ALIP red, 0 deg at the top, counter-clockwise)."""

import argparse
import csv
import math
import os
import shutil

import numpy as np
import pytest

from stlc import cli as main_cli
from stlc.loco import cli
from stlc.loco.options import OptionError, number, parse_push, writable_dir, writable_file
from stlc.outputs import OutputError

SPEC = os.path.join(os.path.dirname(__file__), "..", "..", "specs", "loco", "loco.stl")


@pytest.fixture
def blocker(tmp_path):
    """A regular file: any path below it cannot be created, even by root."""
    f = tmp_path / "a_file"
    f.write_text("x")
    return f


def _main(argv, capsys):
    rc = main_cli.main(argv)
    c = capsys.readouterr()
    return rc, c.out, c.err


def test_parse_push_forms_and_defaults():
    assert parse_push("150,90") == (150.0, 90.0, 0.0, 0.1)
    assert parse_push(" 150 , 90 , 0.5 ") == (150.0, 90.0, 0.5, 0.1)
    assert parse_push("150,90,0.5,0.2") == (150.0, 90.0, 0.5, 0.2)
    for bad, code in (("150", "E702"), ("1,2,3,4,5", "E702"), ("nan,0", "E702"), ("1,inf", "E702"),
                      ("1,0,-0.1", "E702"), ("1,0,0.5,-1", "E702"), ("1e9,0", "E702")):
        with pytest.raises(OptionError) as e:
            parse_push(bad)
        assert e.value.codes == [code]


def test_number_rejects_nan_and_ranges():
    assert number("--x", "0.5", 0, 1) == 0.5
    for v in ("nan", "inf", "-inf", "abc", "2"):
        with pytest.raises(OptionError):
            number("--x", v, 0, 1)
    with pytest.raises(OptionError):
        number("--x", 0.0, 0.0, 1.0, lo_open=True)


def test_writable_paths(tmp_path, blocker):
    assert writable_dir(str(tmp_path / "a" / "b")) and (tmp_path / "a" / "b").is_dir()
    assert list((tmp_path / "a" / "b").iterdir()) == []  # the probe file is gone
    writable_file(str(tmp_path / "v.mp4"), "--video")
    assert not (tmp_path / "v.mp4").exists()  # nothing left behind
    for fn, arg in ((writable_dir, str(blocker / "x")), (lambda p: writable_file(p, "--video"), str(blocker / "v.mp4"))):
        with pytest.raises(OutputError) as e:
            fn(arg)
        assert e.value.codes == ["E704"] and "is a file" in str(e.value)


@pytest.mark.parametrize("argv, code, needle", [
    (["walk", "--controller", "alip", "--push", "nan,90"], "E702", "finite"),
    (["walk", "--controller", "alip", "--push", "100,90,0.25,inf"], "E702", "finite"),
    (["walk", "--controller", "alip", "--duration", "nan"], "E701", "--duration"),
    (["walk", "--controller", "alip", "--param", "w=nan"], "E701", "--param w"),
    (["walk", "--controller", "alip", "--push", "100,90,0.5", "--duration", "0.5"], "E703", "would not fit"),
    (["sweep", "--workers", "0"], "E701", "--workers"),
    (["sweep", "--f-max", "nan"], "E701", "--f-max"),
    (["sweep", "--phases", "0.25,nan"], "E701", "--phases"),
    (["sweep", "--push-duration", "inf"], "E701", "--push-duration"),
    (["sweep", "--duration", "0"], "E701", "--push-duration"),   # the old name still works
    (["sweep", "--iterations", "0"], "E701", "--iterations"),
])
def test_bad_numbers_exit_2_with_a_diagnostic(argv, code, needle, tmp_path, capsys):
    rc, out, err = _main(argv + ["--out", str(tmp_path)], capsys)
    assert rc == 2
    assert err.startswith(f"stlc: error[{code}]") and needle in err and "Traceback" not in err


@pytest.mark.parametrize("cmd", [["walk", "--controller", "alip"], ["sweep", "--controllers", "alip", "--quick"]])
def test_unwritable_out_is_a_diagnostic_before_running(cmd, blocker, capsys):
    """``stlc walk --out /nonexistent_dir/x`` leaked a traceback after the walk (os.makedirs)."""
    rc, out, err = _main(cmd + ["--out", str(blocker / "x")], capsys)
    assert rc == 2 and err.startswith("stlc: error[E704]") and "Traceback" not in err
    assert out == ""  # nothing ran


def test_walk_prints_recovered_once_and_its_trace_is_checkable(tmp_path, capsys):
    """The walk's trace passes through ``stlc check`` with the project's own spec (exit 0 or 1, not
    2), with no NaN in the file; the verdict line says "recovered" once ("recovered: recovered")."""
    rc, out, err = _main(["walk", "--controller", "alip", "--push", "30,0,0.25", "--out", str(tmp_path),
                          "--no-plots"], capsys)
    assert rc == 0
    assert out.splitlines()[0] == "alip: recovered"
    trace = tmp_path / "trace.csv"
    with open(trace) as fh:
        rows = list(csv.reader(fh))
    assert all(math.isfinite(float(v)) for r in rows[1:] for v in r)
    rc, out, err = _main(["check", SPEC, str(trace)], capsys)
    assert rc in (0, 1), err
    assert "phi_loco" in out and "error" not in err


def test_walk_duration_bounds_the_walk(tmp_path, capsys):
    rc, out, err = _main(["walk", "--controller", "alip", "--duration", "1.0", "--out", str(tmp_path),
                          "--no-plots", "--json"], capsys)
    import json

    rep = json.loads(out)
    t = np.loadtxt(tmp_path / "trace.csv", delimiter=",", skiprows=1)[:, 0]
    assert t[-1] <= 1.0 + 1e-9 and rep["recovered"] is False  # too short to walk on: not a success


def test_every_walk_and_sweep_option_has_help_and_defaults_show():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    for p in (cli.add_walk_parser(sub), cli.add_sweep_parser(sub)):
        missing = [a.option_strings for a in p._actions if a.option_strings and not a.help]
        assert not missing, missing
    text = cli.add_walk_parser(argparse.ArgumentParser().add_subparsers()).format_help()
    assert "(default: 5)" in text and "(default: 6.0)" in text and "--duration" in text


def test_compile_nlp_says_what_it_does_and_where_the_cache_is(tmp_path, monkeypatch, capsys):
    """A cold compile of the STL-MPC's NLP was silent for minutes: it now says what is compiled, that it
    happens once, and where the cache is (stderr)."""
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    from stlc.loco.mpc import compile_nlp

    class FakeSolver:
        def name(self):
            return "fake"

        def generate_dependencies(self, fname):
            with open(fname, "w") as fh:
                fh.write("double f(double x) { return 2 * x; }\n")

    cache = tmp_path / "cache"
    monkeypatch.setenv("STLC_CACHE_DIR", str(cache))
    so = compile_nlp(FakeSolver())
    err = capsys.readouterr().err
    assert so is not None and os.path.exists(so)
    assert "compiling the STL-MPC's NLP" in err and str(cache) in err and "first run only" in err
    assert compile_nlp(FakeSolver()) == so and capsys.readouterr().err == ""  # cached: silent


def _rows():
    from stlc.loco.sweep import SweepRow

    return [SweepRow(c, float(d), ph, 100.0 + d / 3 + (80 if c == "stl-mpc" else 0), 10.0, False, 7, "")
            for c in ("alip", "stl-mpc") for ph in (0.0, 0.5) for d in range(0, 360, 30)]


def _assert_polar_convention(fig):
    from matplotlib.colors import to_rgba

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    polar = [a for a in fig.axes if a.name == "polar"]
    assert polar
    for ax in polar:
        assert ax.get_theta_offset() == pytest.approx(math.pi / 2)  # 0 deg (forward) at the top ("N")
        assert ax.get_theta_direction() == 1                 # counter-clockwise: 90 deg (left) on the left
        colours = {ln.get_label(): to_rgba(ln.get_color()) for ln in ax.get_lines()}
        mpc = [v for k, v in colours.items() if k.startswith("STL-MPC")]
        alip = [v for k, v in colours.items() if k.startswith("ALIP")]
        assert mpc and all(c == to_rgba("tab:blue") for c in mpc)
        assert alip and all(c == to_rgba("tab:red") for c in alip)
        # no tick label overlaps another (direction labels vs radial labels)
        boxes = [t.get_window_extent(renderer) for t in ax.get_xticklabels() + ax.get_yticklabels()
                 if t.get_visible() and t.get_text()]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not boxes[i].overlaps(boxes[j]), (i, j)


def test_sweep_spider_plot_convention():
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from stlc.loco.sweep import spider_figure

    fig = spider_figure(_rows())
    try:
        _assert_polar_convention(fig)
    finally:
        plt.close(fig)


def test_cassie_push_limit_plot_convention():
    """docs/img/cassie_push_limits.png had ALIP blue and 0 deg on the right."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from stlc.sim.plots import push_limits_figure

    res = [{"planner": pl, "phase": 0.25, "direction_deg": float(d), "max_force_N": 100.0 + d / 10,
            "impulse_Ns": 10 + d / 100} for pl in ("alip", "stl-mpc") for d in range(0, 360, 30)]
    fig = push_limits_figure(res)
    try:
        _assert_polar_convention(fig)
    finally:
        plt.close(fig)
