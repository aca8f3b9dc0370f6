"""Reading recorded traces: CSV with a ``time`` column, or ``.npz`` with a ``time`` array.

The rules, and the error each breaks:

* ``time`` is the trace's clock, in seconds; it is not a signal (a spec that declares ``signal time``
  gets E426 from ``stlc check``). Times must increase (E422).
* A trace is uniformly sampled: with ``t0`` the first time and ``dt`` the period, sample ``k`` must
  lie within ``TIME_TOLERANCE * dt`` (1 %) of ``t0 + k * dt``. That accepts timestamps written from
  float32 or with clock jitter, and rejects a dropped or doubled sample (E422, naming the line). The
  period is the shortest decimal (at most 12 significant digits) that fits every sample, so a CSV's
  rounded or float32 times give ``dt = 0.01``, not ``0.0100002``.
* Values are real numbers (E421: not a number, a complex or non-numeric array). A non-finite value
  (NaN, inf) is an error only in a column the spec reads (E412, with the file, line and column):
  a NaN in a diagnostic column cannot change the verdict.
* Every column has one value per time (E413 for an ``.npz`` array of another length, E425 for a CSV
  row with another number of fields).

Culprits and errors are reported on the trace's own clock: a trace that starts at ``t = 5 s`` reports
``t = 7.5 s``, not ``t = 2.5 s``.
"""

from __future__ import annotations

import csv
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from . import ir
from .diagnostics import Collector, Diagnostic, TraceError

TIME_TOLERANCE = 0.01        # a sample may sit this fraction of dt off the uniform grid
CLOCK = "time"               # the reserved column


@dataclass
class Trace:
    """A uniformly sampled recorded trace: ``time[k] ~ t0 + k * dt``.

    ``non_finite`` holds, per column, the located error for its first NaN or infinite value; it is
    raised by :meth:`require` only for the columns a spec reads."""

    file: str
    time: "object"            # numpy array
    signals: dict             # name -> numpy array
    dt: float
    non_finite: dict = field(default_factory=dict)   # name -> Diagnostic (E412)
    source: str = ""          # the CSV's text, to show the offending line in errors

    @property
    def n(self) -> int:
        return int(self.time.shape[0])

    @property
    def t0(self) -> float:
        return float(self.time[0]) if self.n else 0.0

    def require(self, names: Iterable[str], declared: Mapping[str, ir.Node] = {}) -> None:
        """Raise the trace's errors that matter to a spec reading the signals ``names``: a NaN or
        infinity in one of them (E412), or the reserved ``time`` used as a signal (E426).
        ``declared`` maps signal names to their declarations, for the location."""
        diags = Collector()
        for name in names:
            if name == CLOCK:
                decl = declared.get(name)
                diags.error("E426", f"'{CLOCK}' is the trace's clock (its reserved first column), not a signal",
                            decl.span if decl is not None else ir.Span(self.file),
                            "rename the signal in the spec and the trace (e.g. 'clock' or 't_s'); the time of "
                            "every sample is read from the 'time' column")
            elif name in self.non_finite:
                diags.items.append(self.non_finite[name])
        diags.raise_if_any(TraceError, {self.file: self.source} if self.source else None)


def read_trace(path: str) -> Trace:
    p = Path(path)
    if not p.exists():
        raise TraceError([Diagnostic("E420", f"no such trace file: {path}", ir.Span(str(path)))])
    if p.is_dir():
        raise TraceError([Diagnostic("E420", f"{path} is a directory, not a trace file", ir.Span(str(path)))])
    if p.suffix == ".npz":
        return _read_npz(p)
    return _read_csv(p)


def _read_npz(p: Path) -> Trace:
    import numpy as np

    file = str(p)
    if not zipfile.is_zipfile(p):
        raise TraceError([Diagnostic("E420", f"{file} is not an .npz archive (a zip of .npy arrays)", ir.Span(file),
                                     "write it with numpy.savez(path, time=..., x=...), or give a CSV file")])
    try:
        data = np.load(p, allow_pickle=False)
        arrays = {key: data[key] for key in data.files}
    except ValueError as exc:
        # numpy refuses object arrays (they would need pickle, which can run code): say so plainly.
        pickled = "pickle" in str(exc)
        raise TraceError([Diagnostic(
            "E421" if pickled else "E420",
            f"{file} holds an array of Python objects, not numbers" if pickled else f"cannot read {file}: {exc}",
            ir.Span(file), "save numeric arrays only (float or int dtype)" if pickled else None)]) from None
    except (OSError, zipfile.BadZipFile, EOFError) as exc:
        raise TraceError([Diagnostic("E420", f"cannot read {file} as .npz: {exc}", ir.Span(file))]) from None
    if CLOCK not in arrays:
        raise TraceError([Diagnostic("E423", f"{file} has no '{CLOCK}' array", ir.Span(file),
                                     f"arrays present: {', '.join(arrays) or 'none'}")])
    diags = Collector()
    signals, non_finite = {}, {}
    n = arrays[CLOCK].shape[0] if arrays[CLOCK].ndim == 1 else None
    for key, a in arrays.items():
        if a.ndim != 1 or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)
                               or a.dtype == np.bool_):
            kind = "complex" if np.issubdtype(a.dtype, np.complexfloating) else f"{a.dtype} {a.ndim}-D"
            diags.error("E421", f"array '{key}' must be a one-dimensional array of real numbers, "
                                f"got a {kind} array", ir.Span(file))
            continue
        if n is not None and a.shape[0] != n:
            diags.error("E413", f"array '{key}' has {a.shape[0]} values but '{CLOCK}' has {n}", ir.Span(file),
                        "every array holds one value per time")
            continue
        a = a.astype(float)
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            non_finite[key] = Diagnostic("E412", f"array '{key}' is not finite at index {int(bad[0])} "
                                                 f"({a[bad[0]]:g})", ir.Span(file))
        signals[key] = a
    diags.raise_if_any(TraceError)
    time = signals.pop(CLOCK)
    if CLOCK in non_finite:
        raise TraceError([non_finite[CLOCK]])
    return Trace(file, time, signals, _uniform_dt(time, file, rows=None), non_finite)


def _read_csv(p: Path) -> Trace:
    import numpy as np

    file = str(p)
    try:
        text = p.read_text(encoding="utf-8-sig")  # spreadsheets often start a CSV with a byte-order mark
    except UnicodeDecodeError as exc:
        line = p.read_bytes()[:exc.start].count(b"\n") + 1
        raise TraceError([Diagnostic("E420", f"{file} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} "
                                             f"at offset {exc.start}): is it a CSV file?",
                                     ir.Span(file, line, 1, 0, 1))]) from None
    except OSError as exc:
        raise TraceError([Diagnostic("E420", f"cannot read {file}: {exc.strerror or exc}", ir.Span(file))]) from None
    if "\0" in text:
        raise TraceError([Diagnostic("E420", f"{file} is a binary file, not a CSV file", ir.Span(file))])
    lines = text.splitlines()
    reader = csv.reader(lines)
    rows = []
    try:
        for row in reader:
            rows.append(row)
    except csv.Error as exc:
        # e.g. a field over csv's size limit (128 kB): no number is that long
        raise TraceError([Diagnostic("E421", f"unreadable CSV row: {exc}", ir.Span(file, reader.line_num, 1, 0, 1),
                                     "a field holds one number")]) from None
    # Skip leading blank lines and '#' comments; remember the line numbers of the rows.
    numbered = [(i + 1, r) for i, r in enumerate(rows) if r and not (r[0].lstrip().startswith("#"))]
    if not numbered:
        raise TraceError([Diagnostic("E414", f"{file} is empty", ir.Span(file))])
    header_line, header = numbered[0]
    header = [h.strip() for h in header]
    if CLOCK not in header:
        hint = f"columns: {', '.join(_short(h) for h in header)}"
        for sep, word in ((";", "';'"), ("\t", "tabs")):
            if len(header) == 1 and sep in header[0]:
                hint = f"the file seems to be separated by {word}: stlc reads comma-separated values"
        raise TraceError([Diagnostic("E423", f"the trace has no '{CLOCK}' column",
                                     ir.Span(file, header_line, 1, 0, 1), hint)], {file: text})
    dupes = {h for h in header if header.count(h) > 1}
    diags = Collector()
    for h in sorted(dupes):
        diags.error("E424", f"column '{_short(h)}' appears twice in the header", ir.Span(file, header_line, 1, 0, 1))
    data = np.full((len(numbered) - 1, len(header)), np.nan)
    non_finite: dict[str, Diagnostic] = {}
    for r, (line_no, row) in enumerate(numbered[1:]):
        if len(row) != len(header):
            diags.error("E425", f"row has {len(row)} fields but the header has {len(header)}",
                        ir.Span(file, line_no, 1, 0, 1))
            continue
        col = 1
        for c, field_text in enumerate(row):
            span = ir.Span(file, line_no, col, 0, max(1, min(len(field_text), 80)))
            try:
                v = float(field_text)
            except ValueError:
                diags.error("E421", f"column '{_short(header[c])}': {_short(field_text.strip())!r} is not a number",
                            span)
                v = math.nan
            else:
                if not math.isfinite(v) and header[c] not in non_finite:
                    non_finite[header[c]] = Diagnostic(
                        "E412", f"column '{_short(header[c])}': {field_text.strip()} is not a finite number", span)
            data[r, c] = v
            col += len(field_text) + 1
        if len(diags.items) > 20:
            break
    diags.raise_if_any(TraceError, {file: text})
    if data.shape[0] == 0:
        raise TraceError([Diagnostic("E414", f"{file} has a header but no data rows", ir.Span(file, header_line, 1))])
    signals = {h: data[:, i] for i, h in enumerate(header)}
    time = signals.pop(CLOCK)
    if CLOCK in non_finite:
        raise TraceError([non_finite.pop(CLOCK)], {file: text})
    return Trace(file, time, signals, _uniform_dt(time, file, [n for n, _ in numbered[1:]], text), non_finite, text)


def _short(text: str, limit: int = 40) -> str:
    """A field as shown in a message: a 5 MB cell must not become a 5 MB error."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _uniform_dt(time, file: str, rows, source: str = "") -> float:
    """The period of a uniformly sampled clock (see the module docstring), or E422."""
    import numpy as np

    n = time.shape[0]
    if n < 2:
        return 1.0
    steps = np.diff(time)
    sources = {file: source} if source else None

    def line_of(i: int) -> ir.Span:
        return ir.Span(file, rows[i] if rows else 0, 1, 0, 1)

    back = np.flatnonzero(steps <= 0)
    if back.size:
        i = int(back[0])
        raise TraceError([Diagnostic("E422", f"time must increase from row to row: t = {time[i]:g} is followed by "
                                             f"t = {time[i + 1]:g}", line_of(i + 1))], sources)
    k = np.arange(n)
    fitted = (time[-1] - time[0]) / (n - 1)
    off = None
    for digits in range(1, 13):  # the shortest decimal period that fits every sample
        dt = float(f"{fitted:.{digits}g}")
        off = np.abs(time - (time[0] + k * dt))
        if dt > 0 and off.max() <= TIME_TOLERANCE * dt:
            return dt
    # Report against the median step: the first sample that is off the grid it sets.
    dt = float(f"{float(np.median(steps)):.12g}")
    off = np.abs(time - (time[0] + k * dt))
    i = int(np.argmax(off > TIME_TOLERANCE * dt))
    raise TraceError([Diagnostic(
        "E422", f"non-uniform sampling: the step from t = {time[i - 1]:.12g} to t = {time[i]:.12g} is "
                f"{time[i] - time[i - 1]:.6g} s but the trace's period is {dt:g} s",
        line_of(i), f"resample the trace uniformly (stlc monitors discrete time; a sample may sit up to "
                    f"{TIME_TOLERANCE:.0%} of the period off the grid)")], sources)
