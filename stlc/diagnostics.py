"""Diagnostics: located, coded, GCC-style messages.

Codes are stable and grouped by family so tests and editors can rely on them:

=====  ==========================================================
E1xx   syntax (the parser)
E2xx   names, imports and types
E3xx   time: intervals, sampling, horizons
E4xx   traces and signals (``stlc check``)
E5xx   backends and encodings (what a backend cannot express)
E6xx   online monitoring
E7xx   command options and outputs (``stlc walk/sweep/sim``; E704 for every command)
=====  ==========================================================

Rendering::

    specs/x.stl:7:12: error[E301]: empty interval [1.0, 0.5]: the lower bound exceeds the upper bound
        always[1.0, 0.5] (com_z >= 0.8)
              ^~~~~~~~~~
      help: did you mean [0.5, 1.0]?
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Iterable, Optional, Sequence

from .ir import NOSPAN, Span


@dataclass(frozen=True)
class Diagnostic:
    code: str
    message: str
    span: Span = NOSPAN
    help: Optional[str] = None
    severity: str = "error"
    notes: tuple[str, ...] = field(default=())

    def render(self, source: Optional[str] = None) -> str:
        """GCC-style text; ``source`` (the file's text) adds the offending line and a caret."""
        where = self.span.file if self.span.file and self.span.file != "<string>" else "stlc"
        if self.span:
            where = f"{where}:{self.span.line}:{self.span.column}"
        lines = [f"{where}: {self.severity}[{self.code}]: {self.message}"]
        if source is not None and self.span:
            text_lines = source.splitlines()
            if 0 < self.span.line <= len(text_lines):
                line = text_lines[self.span.line - 1]
                lines.append("    " + line.expandtabs(1))
                width = max(1, min(self.span.end - self.span.start, len(line) - self.span.column + 1))
                lines.append("    " + " " * (self.span.column - 1) + "^" + "~" * (width - 1))
        for note in self.notes:
            lines.append(f"  note: {note}")
        if self.help:
            lines.append(f"  help: {self.help}")
        return "\n".join(lines)


class StlcError(Exception):
    """Base of every error stlc raises on purpose; carries diagnostics, never a traceback for users."""

    def __init__(self, diagnostics: Sequence[Diagnostic], sources: Optional[dict[str, str]] = None):
        self.diagnostics = list(diagnostics)
        self.sources = dict(sources or {})
        super().__init__(self.render())

    def render(self) -> str:
        return "\n".join(d.render(self.sources.get(d.span.file)) for d in self.diagnostics)

    @property
    def codes(self) -> list[str]:
        return [d.code for d in self.diagnostics]


class SpecError(StlcError):
    """A specification file (or string) is malformed: syntax, names, types or time."""


class TraceError(StlcError):
    """A trace cannot be monitored against a spec: missing, non-numeric or NaN data, bad timing."""


class BackendError(StlcError):
    """A backend is missing, or cannot express (part of) a formula."""


class Collector:
    """Collects diagnostics across a pass so the user sees every error at once."""

    def __init__(self) -> None:
        self.items: list[Diagnostic] = []

    def error(self, code: str, message: str, span: Span = NOSPAN, help: Optional[str] = None) -> None:
        self.items.append(Diagnostic(code, message, span, help))

    def __bool__(self) -> bool:
        return bool(self.items)

    def raise_if_any(self, cls: type[StlcError] = SpecError, sources: Optional[dict[str, str]] = None) -> None:
        if self.items:
            raise cls(self.items, sources)


def did_you_mean(name: str, candidates: Iterable[str]) -> Optional[str]:
    close = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else None
