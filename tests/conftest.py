"""Shared test set-up: make tests/language's helpers (the conformance table, the naive monitor)
importable as ``import conformance`` from every test folder (the backends parametrise over it), and
the Cassie model fixture."""

import sys
from pathlib import Path

import pytest

_LANGUAGE = str(Path(__file__).parent / "language")
if _LANGUAGE not in sys.path:
    sys.path.insert(0, _LANGUAGE)


@pytest.fixture(scope="module")
def model():
    """The Cassie scene; skipped with the reason when the menagerie model cannot be loaded (tests/sim,
    tests/campaign).

    mujoco and quadprog are in requirements.txt: a missing one is an install bug, not a skip.
    """
    from stlc.sim.scene import ModelUnavailable, build_model

    try:
        return build_model()
    except ModelUnavailable as exc:
        pytest.skip(f"Cassie model unavailable: set MENAGERIE_ROOT to a MuJoCo Menagerie root ({exc})")
