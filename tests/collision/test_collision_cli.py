import subprocess
import sys

from stlc.cli import main


def test_collision_help(capsys):
    try:
        main(["collision", "--help"])
    except SystemExit as exc:
        assert exc.code == 0
    out = capsys.readouterr().out
    assert "data" in out and "train" in out


def test_collision_subcommand_help():
    for sub in ("data", "train"):
        r = subprocess.run([sys.executable, "-m", "stlc", "collision", sub, "--help"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert "--seed" in r.stdout and "--out" in r.stdout


def test_collision_listed():
    r = subprocess.run([sys.executable, "-m", "stlc", "--help"], capture_output=True, text=True)
    assert "collision" in r.stdout
