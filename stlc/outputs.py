"""Output paths, checked before the work that fills them (E704).

Every command that writes (``stlc compile -o``, ``stlc walk/sweep/sim --out``, ``stlc sim --video``)
proves its paths writable *first*: a typo in ``--out`` must not cost a two-minute simulation and then
a traceback. The check writes and removes a probe, because permission bits alone do not tell (root
ignores them).
"""

from __future__ import annotations

import os
import tempfile
from typing import Optional

from .diagnostics import Diagnostic, StlcError


class OutputError(StlcError):
    """An output file or folder cannot be written (E704)."""


def output_error(message: str, help: Optional[str] = None) -> OutputError:
    return OutputError([Diagnostic("E704", message, help=help)])


def _why(path: str, exc: OSError) -> str:
    """The reason a path cannot be written, in words (a file in the way reads better than EEXIST)."""
    p = os.path.abspath(path)
    while p and not os.path.exists(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    if p != os.path.abspath(path) and os.path.exists(p) and not os.path.isdir(p):
        return f"{p} is a file, not a directory"
    return exc.strerror or str(exc)


def writable_dir(path: str, option: str = "--out") -> str:
    """Create the directory ``path`` (and its parents) and prove it writable, or raise E704."""
    if not path:
        raise output_error(f"{option} must not be empty")
    try:
        os.makedirs(path, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".stlc-write-test-", dir=path)
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        raise output_error(f"cannot write {option} {path}: {_why(path, exc)}",
                           f"choose a directory you can write to with {option} DIR") from None
    return path


def writable_file(path: str, option: str) -> str:
    """Make sure the file ``path`` can be written (its directory is created), or raise E704.

    Nothing is left behind: a file that did not exist before is removed again."""
    if not path:
        raise output_error(f"{option} must not be empty")
    if os.path.isdir(path):
        raise output_error(f"cannot write {option} {path}: it is a directory")
    parent = os.path.dirname(os.path.abspath(path))
    existed = os.path.exists(path)
    try:
        os.makedirs(parent, exist_ok=True)
        with open(path, "ab"):
            pass
        if not existed:
            os.remove(path)
    except OSError as exc:
        raise output_error(f"cannot write {option} {path}: {_why(path, exc)}",
                           f"choose a path you can write to with {option}") from None
    return path


def write_failed(what: str, path: str, exc: OSError) -> OutputError:
    """E704 for a write that failed after the checks (disk full, the directory removed meanwhile)."""
    return output_error(f"cannot write {what} {path}: {getattr(exc, 'strerror', None) or exc}")
