"""``stlc sim``'s options are all checked before anything is simulated (no model, no MuJoCo run):
unwritable outputs, non-finite or out-of-range numbers, a push that would start after the end of the
run. Each is a diagnostic with exit status 2, through ``stlc.cli.main`` as a user runs it."""

import time

import pytest

from stlc import cli


def _main(argv, capsys):
    t0 = time.perf_counter()
    rc = cli.main(argv)
    wall = time.perf_counter() - t0
    captured = capsys.readouterr()
    return rc, captured.out, captured.err, wall


@pytest.fixture
def blocker(tmp_path):
    """A regular file: any path below it cannot be created, even by root."""
    f = tmp_path / "a_file"
    f.write_text("x")
    return f


@pytest.mark.parametrize("argv, code, needle", [
    (["--speed", "nan"], "E701", "--speed"),
    (["--speed", "inf"], "E701", "--speed"),
    (["--speed", "3"], "E701", "--speed"),
    (["--duration", "nan"], "E701", "--duration"),
    (["--duration", "0"], "E701", "--duration"),
    (["--push-after", "nan"], "E701", "--push-after"),
    (["--qp-rate", "nan"], "E701", "--qp-rate"),
    (["--push", "nan,90,0.25,0.1"], "E702", "finite"),
    (["--push", "100,inf"], "E702", "finite"),
    (["--push", "100,90,0.25,0.1,7"], "E702", "2 to 4"),
    (["--push=-5,90"], "E702", "force"),
    (["--push", "100,90,1.2"], "E702", "phase"),
    (["--push", "100,90,0.25,0"], "E702", "duration"),
    # the push would start after the end of the run: reported "no fall (recovered)" with exit 0 before
    (["--push", "100,90,0.25,0.1", "--duration", "2"], "E703", "would not fit"),
    (["--push", "100,90,0.25,0.1", "--duration", "8", "--push-after", "7.5"], "E703", "would not fit"),
    (["--steps-after", "2"], "E701", "needs --push"),
    (["--steps-after", "0", "--push", "100,90"], "E701", "--steps-after"),
    (["--speed-ramp", "nan"], "E701", "--speed-ramp"),
    (["--speed-ramp=-1"], "E701", "--speed-ramp"),
    (["--speed-ramp", "12", "--duration", "10"], "E701", "never reach"),
    (["--speed-ramp", "2", "--planner", "stl-mpc"], "E701", "ALIP planner only"),
    (["--snapshots", "s.png"], "E701", "needs --push"),
    (["--snapshots", "s.mp4", "--push", "100,90"], "E704", ".png"),
])
def test_bad_numbers_exit_2_before_simulating(argv, code, needle, tmp_path, capsys):
    rc, out, err, wall = _main(["sim", *argv, "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert rc == 2, err
    assert err.startswith(f"stlc: error[{code}]") and needle in err
    assert "Traceback" not in err and "stlc sim:" not in err
    assert wall < 10  # nothing was simulated (a run takes minutes)


def test_unwritable_video_fails_before_the_simulation(blocker, tmp_path, capsys):
    """--video under a path that cannot be created: exit 2 at once (it failed ~140 s later, after the
    whole run, with a traceback)."""
    rc, out, err, wall = _main(["sim", "--video", str(blocker / "d" / "v.mp4"), "--out", str(tmp_path / "o"),
                                "--quiet"], capsys)
    assert rc == 2 and err.startswith("stlc: error[E704]") and "--video" in err and "is a file" in err
    assert "Traceback" not in err and wall < 10
    assert not (tmp_path / "o" / "trace.csv").exists()


def test_unwritable_out_fails_before_the_simulation(blocker, capsys):
    rc, out, err, wall = _main(["sim", "--out", str(blocker / "o"), "--quiet"], capsys)
    assert rc == 2 and err.startswith("stlc: error[E704]") and "--out" in err and "Traceback" not in err


def test_sim_help_shows_defaults_and_every_option_has_help():
    import argparse

    from stlc.sim import cli as sim_cli

    parser = argparse.ArgumentParser()
    p = sim_cli.add_parser(parser.add_subparsers())
    missing = [a.option_strings for a in p._actions if a.option_strings and not a.help]
    assert not missing
    text = p.format_help()
    assert "(default: 10.0)" in text and "(default: sim_out)" in text and "(default: 3.0)" in text
    # the same --push form and help as stlc walk
    from stlc.loco.options import PUSH_METAVAR

    assert PUSH_METAVAR in text


def test_sim_and_walk_push_have_the_same_form_and_defaults():
    from stlc.loco.reduced_sim import Push as WalkPush
    from stlc.sim.run import Push as SimPush

    for text in ("150,90", "150,90,0.25", "150,90,0.25,0.2"):
        w, s = WalkPush.parse(text), SimPush.parse(text)
        assert (w.force, w.direction_deg, w.phase, w.duration) == (s.force, s.direction_deg, s.phase, s.duration)
    s = SimPush.parse("150,90")
    assert (s.phase, s.duration) == (0.0, 0.1)


@pytest.mark.parametrize("value, needle", [("soon", "measured"), ("nan", "--planner-latency"),
                                           ("-0.01", "--planner-latency"), ("5", "--planner-latency")])
def test_bad_planner_latency_exits_2_before_simulating(value, needle, tmp_path, capsys):
    rc, out, err, wall = _main(["sim", f"--planner-latency={value}", "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert rc == 2, err
    assert err.startswith("stlc: error[E701]") and needle in err
    assert wall < 10


def test_planner_latency_and_wbc_values_are_parsed():
    import argparse

    from stlc.sim import cli as sim_cli

    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    sim_cli.add_parser(sub)
    a = p.parse_args(["sim"])
    assert a.wbc == sim_cli.DEFAULT_WBC and sim_cli.parse_latency(a.planner_latency) == 0.033
    assert sim_cli.parse_latency("measured") == "measured" and sim_cli.parse_latency("0.033") == 0.033
    assert sim_cli.parse_latency("0") == 0.0
    assert p.parse_args(["sim", "--wbc", "passivity"]).wbc == "passivity"


def test_unknown_wbc_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["sim", "--wbc", "lqr", "--out", str(tmp_path / "o"), "--quiet"])
    assert exc.value.code == 2
    assert "--wbc" in capsys.readouterr().err


def test_speed_ramp_seconds_become_the_config_rate(monkeypatch, tmp_path):
    """--speed-ramp S: the command rises from 0 to --speed in S seconds, i.e. SimConfig.speed_ramp =
    |speed| / S m/s^2 (1.0 m/s over 2 s: 0.5 m/s^2); 0 (the default) is no ramp."""
    from stlc.sim import cli as sim_cli
    from stlc.sim import run as sim_run

    seen = []

    class Stop(BaseException):  # past the CLI's last-resort handler of Exception
        pass

    def fake_simulate(cfg):
        seen.append(cfg.speed_ramp)
        raise Stop

    monkeypatch.setattr(sim_run, "simulate", fake_simulate)
    for argv, want in ((["--speed", "1.0", "--speed-ramp", "2"], 0.5), (["--speed", "-0.2", "--speed-ramp", "4"], 0.05),
                       (["--speed", "0.6"], 0.0)):
        with pytest.raises(Stop):
            cli.main(["sim", *argv, "--out", str(tmp_path / "o"), "--quiet", "--no-plots"])
        assert seen[-1] == pytest.approx(want)
    assert "--speed-ramp" in sim_cli.__doc__


@pytest.mark.parametrize("planner, speed, edge", [("stl-mpc", 0.0, "v_lo"), ("stl-mpc", 1.0, "v_hi"),
                                                  ("stl-mpc", -1.0, "v_hi"), ("stl-mpc", 0.6, None),
                                                  ("stl-mpc", 0.9, None), ("alip", 0.0, None)])
def test_a_speed_the_mpc_spec_forbids_is_warned_of(planner, speed, edge, tmp_path, capsys):
    """The STL-MPC walks at the edge of its spec's region when the command's apex speed lies outside
    it (at --speed 0 it walked 0.23 m/s, at 1.0 0.80 m/s: bench/README.md). By hand, for the sim's
    gait (H = 0.8 m, T = 0.35 s): w = sqrt(9.81 / 0.8) = 3.502 1/s, cosh(w T / 2) = 1.194, so the
    apex speed is 0 at 0 m/s (< v_lo = 0.2), 0.84 at +-1.0 (> v_hi = 0.8), 0.50 at 0.6 and 0.75 at
    0.9 (inside). ALIP has no such spec."""
    import argparse

    from stlc.sim import cli as sim_cli

    p = argparse.ArgumentParser()
    sim_cli.add_parser(p.add_subparsers())
    args = p.parse_args(["sim", "--planner", planner, f"--speed={speed}", "--out", str(tmp_path / "o"), "--quiet"])
    sim_cli.validate(args)
    err = capsys.readouterr().err
    if edge is None:
        assert "Riemannian region" not in err
        return
    assert err.startswith("stlc: warning:") and f"param {edge} at " in err
    assert "params.stl:2" in err and "[0.2, 0.8] m/s" in err  # where the region is declared
    assert f"apex speed of {0.0 if speed == 0 else 0.84:.2f} m/s" in err
