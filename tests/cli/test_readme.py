"""The README's shown outputs are the program's: every block introduced by an
``<!-- output of: COMMAND ... -->`` comment is compared with what COMMAND prints (stdout and stderr),
run from the repository root (or, when the comment says ``where FILE holds:``, from a folder holding
that file). A drifted caret column or robustness fails here, not in a newcomer's first hour."""

import re
import shlex
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "language"))
from test_cli_language import stlc  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"<!-- output of: (?P<command>stlc [^(\n]*?)\s*\(tests/cli/test_readme\.py\)"
                    r"(?:, where (?P<file>\S+) holds:\n(?P<content>.*?))?\s*-->\n(?P<block>(?:    [^\n]*\n|\n)+)",
                    re.S)


def shown_outputs():
    text = (ROOT / "README.md").read_text()
    found = [m.groupdict() for m in MARKER.finditer(text)]
    assert len(found) == text.count("<!-- output of:"), "a README output marker the test cannot read"
    return found


def test_the_readme_shows_outputs_to_check():
    assert len(shown_outputs()) >= 2  # the main job and the diagnostic example


@pytest.mark.parametrize("shown", shown_outputs(), ids=lambda s: s["command"])
def test_readme_output_is_what_the_program_prints(shown, tmp_path):
    cwd = ROOT
    if shown["file"]:
        cwd = tmp_path
        (tmp_path / shown["file"]).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / shown["file"]).write_text(shown["content"])
    args = shlex.split(shown["command"])[1:]
    result = stlc(*args, cwd=cwd)
    expected = "\n".join(line[4:] for line in shown["block"].rstrip("\n").splitlines()).strip("\n")
    assert (result.stdout + result.stderr).rstrip("\n") == expected
