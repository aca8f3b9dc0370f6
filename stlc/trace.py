"""Reading recorded traces: CSV with a ``time`` column, or ``.npz`` with a ``time`` array.

A trace must be uniformly sampled: every time step equals the median step to 1e-6 relative
(error E422 otherwise, naming the line). Every value must be a finite number (E421/E412, with the
file, line and column).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from . import ir
from .diagnostics import Collector, Diagnostic, TraceError

UNIFORM_TOLERANCE = 1e-6


@dataclass
class Trace:
    file: str
    time: "object"            # numpy array
    signals: dict             # name -> numpy array
    dt: float

    @property
    def n(self) -> int:
        return int(self.time.shape[0])


def read_trace(path: str) -> Trace:
    import numpy as np

    p = Path(path)
    if not p.exists():
        raise TraceError([Diagnostic("E420", f"no such trace file: {path}", ir.Span(path))])
    if p.suffix == ".npz":
        return _read_npz(p)
    return _read_csv(p)


def _read_npz(p: Path) -> Trace:
    import numpy as np

    try:
        data = np.load(p, allow_pickle=False)
    except Exception as exc:  # numpy raises several types for a corrupt archive
        raise TraceError([Diagnostic("E420", f"cannot read {p} as .npz: {exc}", ir.Span(str(p)))]) from None
    if "time" not in data.files:
        raise TraceError([Diagnostic("E423", f"{p} has no 'time' array", ir.Span(str(p)),
                                     f"arrays present: {', '.join(data.files)}")])
    diags = Collector()
    signals = {}
    for key in data.files:
        a = data[key]
        if a.ndim != 1 or not np.issubdtype(a.dtype, np.number):
            diags.error("E421", f"array '{key}' must be a one-dimensional numeric array", ir.Span(str(p)))
            continue
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            diags.error("E412", f"array '{key}' is not finite at index {int(bad[0])}", ir.Span(str(p)))
        signals[key] = a.astype(float)
    diags.raise_if_any(TraceError)
    time = signals.pop("time")
    return Trace(str(p), time, signals, _uniform_dt(time, str(p), rows=None))


def _read_csv(p: Path) -> Trace:
    import numpy as np

    file = str(p)
    try:
        text = p.read_text(encoding="utf-8-sig")  # spreadsheets often start a CSV with a byte-order mark
    except (OSError, UnicodeDecodeError) as exc:
        raise TraceError([Diagnostic("E420", f"cannot read {file}: {exc}", ir.Span(file))]) from None
    lines = text.splitlines()
    rows = list(csv.reader(lines))
    # Skip leading blank lines and '#' comments; remember the line numbers of the rows.
    numbered = [(i + 1, r) for i, r in enumerate(rows) if r and not (r[0].lstrip().startswith("#"))]
    if not numbered:
        raise TraceError([Diagnostic("E414", f"{file} is empty", ir.Span(file))])
    header_line, header = numbered[0]
    header = [h.strip() for h in header]
    if "time" not in header:
        hint = f"columns: {', '.join(header)}"
        for sep, word in ((";", "';'"), ("\t", "tabs")):
            if len(header) == 1 and sep in header[0]:
                hint = f"the file seems to be separated by {word}: stlc reads comma-separated values"
        raise TraceError([Diagnostic("E423", "the trace has no 'time' column", ir.Span(file, header_line, 1, 0, 1),
                                     hint)])
    dupes = {h for h in header if header.count(h) > 1}
    diags = Collector()
    for h in sorted(dupes):
        diags.error("E424", f"column '{h}' appears twice in the header", ir.Span(file, header_line, 1, 0, 1))
    data = np.full((len(numbered) - 1, len(header)), np.nan)
    for r, (line_no, row) in enumerate(numbered[1:]):
        if len(row) != len(header):
            diags.error("E425", f"row has {len(row)} fields but the header has {len(header)}",
                        ir.Span(file, line_no, 1, 0, 1))
            continue
        col = 1
        for c, field in enumerate(row):
            try:
                v = float(field)
            except ValueError:
                diags.error("E421", f"column '{header[c]}': {field.strip()!r} is not a number",
                            ir.Span(file, line_no, col, 0, max(1, len(field))))
                v = math.nan
            else:
                if not math.isfinite(v):
                    diags.error("E412", f"column '{header[c]}': {field.strip()} is not a finite number",
                                ir.Span(file, line_no, col, 0, max(1, len(field))))
            data[r, c] = v
            col += len(field) + 1
        if len(diags.items) > 20:
            break
    diags.raise_if_any(TraceError, {file: text})
    if data.shape[0] == 0:
        raise TraceError([Diagnostic("E414", f"{file} has a header but no data rows", ir.Span(file, header_line, 1))])
    signals = {h: data[:, i] for i, h in enumerate(header)}
    time = signals.pop("time")
    return Trace(file, time, signals, _uniform_dt(time, file, [n for n, _ in numbered[1:]], text))


def _uniform_dt(time, file: str, rows, source: str = "") -> float:
    import numpy as np

    if time.shape[0] < 2:
        return 1.0
    steps = np.diff(time)
    # The median step, to 12 significant digits: a CSV's rounded times must not leak into the period.
    dt = float(f"{float(np.median(steps)):.12g}")
    if not dt > 0:
        raise TraceError([Diagnostic("E422", "time must increase from row to row", ir.Span(file))])
    bad = np.flatnonzero(np.abs(steps - dt) > UNIFORM_TOLERANCE * dt)
    if bad.size:
        i = int(bad[0])
        line = rows[i + 1] if rows else 0
        raise TraceError([Diagnostic(
            "E422", f"non-uniform sampling: the step from t = {time[i]:g} to t = {time[i + 1]:g} is "
                    f"{steps[i]:g} s but the trace's period is {dt:g} s",
            ir.Span(file, line, 1, 0, 1), "resample the trace uniformly (stlc monitors discrete time)")],
            {file: source} if source else None)
    return dt
