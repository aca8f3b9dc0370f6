"""``stlc campaign`` / ``stlc sweep`` options: a bad one is one E70x diagnostic and exit 2, before any
work; every code raised is in docs/language.md's table."""

import pathlib
import re

import pytest

from stlc.cli import main

DOC = (pathlib.Path(__file__).parents[2] / "docs" / "language.md").read_text()


@pytest.fixture
def blocker(tmp_path):
    p = tmp_path / "file"
    p.write_text("x")
    return p


def _run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("argv, code, needle", [
    (["--model", "biped"], "E701", "--model"),
    (["--phases", "0.25,1.0"], "E701", "--phases"),
    (["--phases", ","], "E701", "--phases"),
    (["--directions", "90,nan"], "E701", "--directions"),
    (["--directions", "360"], "E701", "--directions"),
    (["--series", "alip,pid"], "E701", "unknown series pid"),
    (["--workers", "0"], "E701", "--workers"),
    (["--scheduler", "nowhere"], "E701", "--scheduler"),
    (["--iterations", "0"], "E701", "--iterations"),
    (["--f-max", "-5"], "E701", "--f-max"),
    (["--settings", "/nonexistent/campaign.toml"], "E706", "no such file"),
])
def test_bad_campaign_options_are_diagnostics(argv, code, needle, tmp_path, capsys):
    rc, out, err = _run(["campaign", *argv, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and err.startswith(f"stlc: error[{code}]") and needle in err and "Traceback" not in err
    assert out == "" and not (tmp_path / "o" / "records").exists()


def test_bad_settings_files_are_diagnostics(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[protocol\n")
    rc, _, err = _run(["campaign", "--settings", str(bad), "--out", str(tmp_path)], capsys)
    assert rc == 2 and "E701" in err and "not a readable TOML" in err
    text = (pathlib.Path(__file__).parents[2] / "specs" / "loco" / "campaign.toml").read_text()
    bad.write_text(text.replace("iterations = 7", "iterations = -1"))
    rc, _, err = _run(["campaign", "--settings", str(bad), "--out", str(tmp_path)], capsys)
    assert rc == 2 and "protocol.iterations" in err


@pytest.mark.parametrize("cmd", [["campaign"], ["sweep", "--controllers", "alip"]])
def test_unwritable_out_is_e704_before_anything_runs(cmd, blocker, capsys):
    rc, out, err = _run([*cmd, "--out", str(blocker / "x")], capsys)
    assert rc == 2 and err.startswith("stlc: error[E704]") and out == ""


def test_sweep_maps_its_controllers_onto_the_series(tmp_path, capsys):
    rc, _, err = _run(["sweep", "--controllers", "alip,lqr", "--out", str(tmp_path)], capsys)
    assert rc == 2 and "unknown controller(s) lqr" in err and "alip-estimate" in err


def test_every_raised_code_is_documented():
    src = "".join(p.read_text() for p in (pathlib.Path(__file__).parents[2] / "stlc" / "campaign").glob("*.py"))
    codes = set(re.findall(r'"(E\d{3})"', src))
    assert codes and all(c in DOC for c in codes), codes


def test_every_campaign_option_has_help_and_the_sweep_alias_keeps_its_options():
    import argparse

    from stlc.loco import cli

    sub = argparse.ArgumentParser().add_subparsers()
    camp, sweep = cli.add_campaign_parser(sub), cli.add_sweep_parser(sub)
    assert not [a.option_strings for a in camp._actions if a.option_strings and not a.help]
    text = " ".join(camp.format_help().split())
    for opt in ("--model", "--phases", "--directions", "--series", "--scheduler", "--workers", "--out"):
        assert opt in text
    sweep_opts = {s for a in sweep._actions for s in a.option_strings}
    assert {"--quick", "--directions", "--phases", "--iterations", "--f-max", "--push-duration", "--duration",
            "--controllers", "--no-cross", "--collision", "--workers", "--out", "--no-progress"} <= sweep_opts
