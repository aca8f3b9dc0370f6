"""The campaign's record key covers the code a trial runs (stlc.campaign.settings.code_digest): the same
files elsewhere give the same key, an edited planner, plant or weights file another."""
import shutil

import stlc
from stlc.campaign.settings import code_digest


def test_code_digest_follows_the_trial_code_not_the_path(tmp_path, monkeypatch):
    src = stlc.__file__.rsplit("/", 1)[0]
    copy = tmp_path / "stlc"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    here = code_digest()
    monkeypatch.setattr(stlc, "__file__", str(copy / "__init__.py"))
    assert code_digest() == here  # keyed by relative path: another checkout of the same code
    planner = copy / "sim" / "planner.py"
    planner.write_text(planner.read_text() + "\n# edited\n")
    edited = code_digest()
    assert edited != here
    weights = copy / "data" / "leg_clearance.npz"
    weights.write_bytes(weights.read_bytes() + b"\0")
    assert code_digest() != edited
