"""``stlc walk`` / ``stlc sweep`` argument handling and outputs (ALIP only: fast, no casadi)."""

import argparse
import csv
import json

import pytest

from stlc.loco import cli


def _run(argv):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cli.add_walk_parser(sub)
    cli.add_sweep_parser(sub)
    args = parser.parse_args(argv)
    return args.run(args)


def test_walk_writes_trace_and_verdict(tmp_path, capsys):
    rc = _run(["walk", "--controller", "alip", "--push", "30,0,0.25,0.1", "--out", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["recovered"] is True and out["phi_loco_after_push"] >= 0
    with open(tmp_path / "trace.csv") as fh:
        header = next(csv.reader(fh))
    assert header[0] == "time" and "sigma_x" in header and "keyframe" in header
    assert (tmp_path / "walk.png").stat().st_size > 0


def test_walk_reports_a_failed_recovery_with_exit_1(tmp_path, capsys):
    rc = _run(["walk", "--controller", "alip", "--push", "150,90,0.25", "--out", str(tmp_path), "--no-plots"])
    assert rc == 1
    assert "NOT recovered" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [
    (["walk", "--push", "1,2,3"], "phase"),
    (["walk", "--push", "abc"], "expects"),
    (["walk", "--param", "v_lo"], "K=V"),
    (["walk", "--steps-after", "1"], "steps-after"),
    (["sweep", "--directions", "0"], "directions"),
    (["sweep", "--phases", "1.5"], "phases"),
    (["sweep", "--controllers", "pid"], "unknown controller"),
    (["walk", "--collision", "capsules"], "--collision must be one of mlp, ellipse"),
    (["sweep", "--collision", "sphere"], "--collision must be one of mlp, ellipse"),
])
def test_bad_arguments_exit_2_with_a_message(argv, msg, tmp_path, capsys):
    rc = _run(argv + ["--out", str(tmp_path)])
    assert rc == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err


def test_alip_only_sweep_writes_csv_and_spider(tmp_path, capsys):
    rc = _run(["sweep", "--controllers", "alip", "--directions", "2", "--phases", "0.25", "--iterations", "2",
               "--workers", "1", "--no-progress", "--out", str(tmp_path)])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "sweep.csv")))
    assert [float(r["direction_deg"]) for r in rows] == [0.0, 180.0]
    assert all(0 < float(r["max_force"]) <= 600 for r in rows)
    assert (tmp_path / "spider.png").stat().st_size > 0


def test_collision_option_has_help_and_defaults_to_the_learned_clearance():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    for p in (cli.add_walk_parser(sub), cli.add_sweep_parser(sub)):
        text = " ".join(p.format_help().split())
        assert "--collision MODEL" in text and "(default: mlp)" in text and "ellipse" in text
    args = parser.parse_args(["walk", "--collision", "ellipse"])
    assert args.collision == "ellipse"
