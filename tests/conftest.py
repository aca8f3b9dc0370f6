"""Shared test set-up: make tests/language's helpers (the conformance table, the naive monitor)
importable as ``import conformance`` from every test folder (the backends parametrise over it)."""

import sys
from pathlib import Path

_LANGUAGE = str(Path(__file__).parent / "language")
if _LANGUAGE not in sys.path:
    sys.path.insert(0, _LANGUAGE)
