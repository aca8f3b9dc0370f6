"""Checks of the experiment commands' options (``stlc walk``, ``stlc sweep``, ``stlc sim``).

Every option is checked *before* anything is simulated: a bad value, a push that would not happen
inside the run, or an output path that cannot be written is one clear diagnostic and exit status 2,
never a traceback, a NaN or a result lost at the end of a long run. The diagnostics are
:class:`OptionError` (a :class:`stlc.diagnostics.StlcError`, so ``stlc``'s ``main`` renders them too),
in the E7xx family:

=====  =====================================================================================
E701   a numeric option is not a finite number or lies outside its range
E702   ``--push`` is malformed (not 2 to 4 numbers, or a value out of range)
E703   the push would not happen inside the run (it would start after the run ends)
E704   an output path cannot be written (any command; raised by :mod:`stlc.outputs`)
E705   a requested push was never applied during the run (the run ended or fell before it)
E706   something the experiment needs is missing: the Cassie model, a renderer, a video encoder,
       an optional package (casadi, ...)
E707   the simulation itself failed (numerical instability, a planner error, ...)
=====  =====================================================================================

``--push`` has one form in every command: ``FORCE,DIRECTION_DEG[,PHASE[,DURATION]]`` -- force [N]
on the CoM / pelvis towards DIRECTION_DEG (0 forward, 90 left, counter-clockwise seen from above),
starting at stance phase PHASE in [0, 1) of a left-leg stance (default 0), for DURATION seconds
(default 0.1). Importing this module is cheap (no numpy).
"""

from __future__ import annotations

import functools
import math
import sys
from typing import Callable, Optional

from ..diagnostics import Diagnostic, StlcError
from ..outputs import writable_dir, writable_file, write_failed  # noqa: F401 (re-exported)

__all__ = ["OptionError", "option_error", "number", "integer", "choice", "parse_push", "writable_dir", "writable_file",
           "report", "guarded", "warn", "PUSH_METAVAR", "PUSH_HELP", "PUSH_DEFAULT_PHASE",
           "PUSH_DEFAULT_DURATION", "PUSH_FORCE_MAX", "PUSH_DURATION_MAX"]

PUSH_DEFAULT_PHASE = 0.0
PUSH_DEFAULT_DURATION = 0.1
PUSH_FORCE_MAX = 10000.0       # [N]; far beyond anything either robot can take, short of absurd input
PUSH_DURATION_MAX = 5.0        # [s]
PUSH_METAVAR = "FORCE,DIR_DEG[,PHASE[,DURATION]]"
PUSH_HELP = ("push: FORCE [N] towards DIR_DEG (0 forward, 90 left, counter-clockwise seen from above), "
             "starting at stance phase PHASE in [0,1) of a left-leg stance (default 0), lasting DURATION "
             "s (default 0.1)")


class OptionError(StlcError, ValueError):
    """An option of an experiment command is unusable (codes E7xx, see the module docstring).

    Also a ``ValueError``, so callers of e.g. ``Push.parse`` that catch ``ValueError`` keep working."""


def option_error(code: str, message: str, help: Optional[str] = None) -> OptionError:
    return OptionError([Diagnostic(code, message, help=help)])


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def number(option: str, value, lo: Optional[float] = None, hi: Optional[float] = None, *,
           lo_open: bool = False, hi_open: bool = False, code: str = "E701", help: Optional[str] = None) -> float:
    """``value`` as a float, finite and within [lo, hi] (open ends on request), or an E701 error."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise option_error(code, f"{option} expects a number, got {value!r}", help) from None
    if not math.isfinite(x):
        raise option_error(code, f"{option} must be a finite number, got {value!r}", help)
    below = lo is not None and (x <= lo if lo_open else x < lo)
    above = hi is not None and (x >= hi if hi_open else x > hi)
    if below or above:
        lo_s = "(-inf" if lo is None else ("(" if lo_open else "[") + _fmt(float(lo))
        hi_s = "inf)" if hi is None else _fmt(float(hi)) + (")" if hi_open else "]")
        raise option_error(code, f"{option} must be in {lo_s}, {hi_s}, got {_fmt(x)}", help)
    return x


def integer(option: str, value, lo: Optional[int] = None, hi: Optional[int] = None, *,
            help: Optional[str] = None) -> int:
    """``value`` as an int within [lo, hi], or an E701 error."""
    if isinstance(value, float) and not value.is_integer():
        raise option_error("E701", f"{option} expects a whole number, got {value!r}", help)
    try:
        n = int(value)
    except (TypeError, ValueError, OverflowError):
        raise option_error("E701", f"{option} expects a whole number, got {value!r}", help) from None
    if (lo is not None and n < lo) or (hi is not None and n > hi):
        rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        raise option_error("E701", f"{option} must be in {rng}, got {n}", help)
    return n


def choice(option: str, value, choices, *, help: Optional[str] = None) -> str:
    """``value`` as one of ``choices`` (strings, compared exactly), or an E701 error."""
    v = str(value).strip()
    if v not in choices:
        raise option_error("E701", f"{option} must be one of {', '.join(choices)}, got {value!r}", help)
    return v


def parse_push(text: str) -> tuple:
    """``FORCE,DIR_DEG[,PHASE[,DURATION]]`` -> (force, direction_deg, phase, duration), checked (E702)."""
    parts = [p.strip() for p in str(text).split(",")]
    if parts and parts[-1] == "":
        parts = parts[:-1]
    if not 2 <= len(parts) <= 4 or any(p == "" for p in parts):
        raise option_error("E702", f"--push expects {PUSH_METAVAR} (2 to 4 numbers), got {text!r}",
                           "e.g. --push 150,90,0.25,0.1: 150 N to the left at phase 0.25 for 0.1 s")
    vals = []
    for name, p in zip(("FORCE", "DIR_DEG", "PHASE", "DURATION"), parts):
        try:
            v = float(p)
        except ValueError:
            raise option_error("E702", f"--push values must be numbers: {name} is {p!r} (in {text!r})") from None
        if not math.isfinite(v):
            raise option_error("E702", f"--push values must be finite numbers: {name} is {p!r} (in {text!r})")
        vals.append(v)
    vals += [PUSH_DEFAULT_PHASE, PUSH_DEFAULT_DURATION][len(vals) - 2:]
    force, direction, phase, duration = vals
    if not 0.0 <= force <= PUSH_FORCE_MAX:
        raise option_error("E702", f"push force must be in [0, {PUSH_FORCE_MAX:g}] N, got {force:g}",
                           "use the direction to reverse a push")
    if not 0.0 <= phase < 1.0:
        raise option_error("E702", f"push phase must be in [0, 1), got {phase:g}")
    if not 0.0 < duration <= PUSH_DURATION_MAX:
        raise option_error("E702", f"push duration must be in (0, {PUSH_DURATION_MAX:g}] s, got {duration:g}")
    return force, direction, phase, duration


def report(exc: StlcError) -> int:
    """Print a diagnostic to stderr; returns exit status 2."""
    print(exc.render(), file=sys.stderr)
    return 2


def warn(message: str) -> None:
    print(f"stlc: warning: {message}", file=sys.stderr)


def guarded(run: Callable) -> Callable:
    """Wrap a command's ``run(args)``: an :class:`OptionError` (or E704) becomes a printed diagnostic and exit 2
    (``stlc``'s ``main`` does the same; this covers callers that invoke ``run`` directly)."""

    @functools.wraps(run)
    def wrapper(args) -> int:
        try:
            return run(args)
        except StlcError as exc:  # OptionError, or an OutputError from stlc.outputs
            return report(exc)

    return wrapper
