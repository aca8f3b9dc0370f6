"""Golden files: ``assert_golden(name, text)`` compares with tests/language/golden/NAME; run with
``STLC_UPDATE_GOLDEN=1`` to (re)write them after checking the diff by eye."""

import os
from pathlib import Path

GOLDEN = Path(__file__).parent / "golden"


def assert_golden(name: str, actual: str) -> None:
    path = GOLDEN / name
    if os.environ.get("STLC_UPDATE_GOLDEN") == "1":
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(actual)
        return
    assert path.exists(), f"no golden file {path}; run with STLC_UPDATE_GOLDEN=1 to create it"
    expected = path.read_text()
    assert actual == expected, (f"{name} differs from its golden file (STLC_UPDATE_GOLDEN=1 rewrites it)\n"
                                f"--- expected\n{expected}\n--- actual\n{actual}")
