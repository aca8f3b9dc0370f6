"""Loading spec files and the public :class:`Document` API.

:func:`load` reads a spec file (UTF-8; a BOM is allowed); :func:`loads` takes the spec's text as a
string, with an optional ``file`` name used in messages and to resolve imports. Both return a
:class:`Document` and raise :class:`SpecError` with every diagnostic.

How ``import "path"`` resolves (there is no search path):

* a relative path is relative to the folder of the importing file; for :func:`loads` without a
  ``file`` (or with a ``<...>`` name), relative to the current working directory;
* absolute paths and ``..`` are allowed (``import "../common.stl"``);
* the path must end in ``.stl`` (E222): an import never opens a file that is not a spec;
* an imported file's declarations are visible to the importer (transitively); a file imported twice
  (a diamond) is loaded once; a cycle of imports is E220, a missing or unreadable file E221;
* a name declared twice, in one file or across imports, is E204.

A file that is not UTF-8 text, or holds NUL bytes (a binary file), is E104, located at the first bad
byte. Messages quote source lines only from files that end in ``.stl`` (or text given to
:func:`loads` under a ``<...>`` name): a file with another name that does not parse is reported as
"not a spec file" with the position of the first error, never with its content.
"""

from __future__ import annotations

import math
import numbers
import os
from collections import abc
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Optional

from . import ir, passes
from .diagnostics import Collector, Diagnostic, SpecError, TraceError, did_you_mean
from .semantics import Semantics, Standard, as_semantics
from .syntax import parse

if TYPE_CHECKING:
    from .compiled import CompiledSpec

SPEC_SUFFIX = ".stl"


# ---------------------------------------------------------------------------- argument checks
def _describe(value: Any) -> str:
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{type(value).__name__} {text}"


def _check_dt(dt: Any, file: str = "<string>") -> float:
    """``dt`` as a float: a ``TypeError`` for a non-number, E305 for one that is not positive and finite."""
    if type(dt) is float:   # the common case, kept cheap
        value = dt
    elif isinstance(dt, bool) or not isinstance(dt, numbers.Real):
        raise TypeError(f"dt must be the sampling period in seconds (a number), got {_describe(dt)}")
    else:
        value = float(dt)
    if not (0.0 < value < math.inf):   # also false for NaN
        raise SpecError([Diagnostic("E305", f"the sampling period must be positive and finite, got {dt!r}",
                                    ir.Span(file))])
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _check_overrides(params: Any, *, numeric: bool, file: str = "<string>") -> dict[str, Any]:
    """Validate a ``params=`` argument: ``None`` (no overrides) or a mapping of param name to value.

    ``numeric``: every value must be a real number (params fixed at load time, and the numpy and
    online monitors); otherwise a backend's symbol or tensor is let through, but not ``None``, text or
    ``bool``. A non-finite number is E214 either way (a NaN bound or term is never silently used)."""
    if params is None:
        return {}
    if not isinstance(params, abc.Mapping):
        raise TypeError(f"params must be a mapping of param name to value (or None), got {_describe(params)}")
    out: dict[str, Any] = {}
    diags = Collector()
    for key, value in params.items():
        if not isinstance(key, str):
            raise TypeError(f"params: a param name must be a str, got {_describe(key)}")
        if _is_number(value):
            if not math.isfinite(value):
                diags.error("E214", f"param '{key}' is given the value {float(value)!r}; a param must be a finite "
                                    f"number", ir.Span(file))
        elif numeric or value is None or isinstance(value, (bool, str, bytes)):
            shape = getattr(value, "shape", None)
            got = f"{type(value).__name__} of shape {tuple(shape)}" if shape is not None else _describe(value)
            raise TypeError(f"params['{key}'] must be a number, got {got}"
                            + ("; a value that varies over time is a signal" if shape else ""))
        out[key] = value
    diags.raise_if_any(SpecError)
    return out


def _as_mapping(signals: Any, argument: str = "signals") -> Mapping[str, Any]:
    if isinstance(signals, abc.Mapping):
        return signals
    if hasattr(signals, "keys") and hasattr(signals, "__getitem__") and not isinstance(signals, (str, bytes)):
        return {k: signals[k] for k in signals.keys()}  # a pandas DataFrame: its columns
    raise TypeError(f"{argument} must be a mapping of signal name to samples (e.g. a dict of arrays), "
                    f"got {_describe(signals)}")


# ---------------------------------------------------------------------------- reading files
def _decode(data: bytes, file: str) -> tuple[Optional[str], Optional[Diagnostic]]:
    """The text of a spec file, or an E104 diagnostic at its first NUL byte or invalid UTF-8 byte."""
    nul = data.find(b"\0")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = exc.start
        if nul < 0 or bad < nul:
            return None, Diagnostic("E104", f"{file} is not UTF-8 text: byte 0x{data[bad]:02x} here is not valid "
                                            f"UTF-8", _byte_span(data, bad, file),
                                    "spec files are UTF-8; re-save it as UTF-8 (a Latin-1 accent in a comment "
                                    "is enough to cause this)")
    if nul >= 0:
        return None, Diagnostic("E104", f"{file} is not a spec file: it holds binary data (a NUL byte here)",
                                _byte_span(data, nul, file))
    return text, None


def _byte_span(data: bytes, pos: int, file: str) -> ir.Span:
    line = data.count(b"\n", 0, pos) + 1
    start = data.rfind(b"\n", 0, pos) + 1
    prefix = data[start:pos]
    if line == 1 and prefix.startswith(b"\xef\xbb\xbf"):
        prefix = prefix[3:]
    column = len(prefix.decode("utf-8", errors="replace")) + 1
    return ir.Span(file, line, column, pos, pos + 1)


def read_spec_file(path: str | os.PathLike) -> str:
    """The text of a spec file: E221 if it cannot be read, E104 if it is not UTF-8 text."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SpecError([Diagnostic("E221", f"cannot read spec file: {exc.strerror or exc}",
                                    ir.Span(str(path)))]) from None
    text, diag = _decode(data, str(path))
    if diag is not None:
        raise SpecError([diag])
    return text  # type: ignore[return-value]


def _shows_source(file: str) -> bool:
    """Whether messages may quote lines of ``file``: only spec files (``.stl``) and ``<...>`` strings."""
    return file.endswith(SPEC_SUFFIX) or file.startswith("<")


# ---------------------------------------------------------------------------- loading
def load(path: str | os.PathLike, params: Optional[Mapping[str, float]] = None) -> "Document":
    """Load a ``.stl`` file (and its imports); ``params`` overrides param values (``None``: none).

    Raises :class:`SpecError` with every diagnostic; a ``TypeError`` for a ``path`` that is not a
    ``str``/``os.PathLike`` or ``params`` that is not a mapping of numbers. See the module docstring
    for how imports resolve."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a file path (str or os.PathLike), got {_describe(path)}")
    text = read_spec_file(path)
    return loads(text, os.fspath(path), params)


def loads(text: str, file: str = "<string>", params: Optional[Mapping[str, float]] = None) -> "Document":
    """Load a spec from its text.

    ``file`` names it in messages and anchors imports: they resolve relative to ``file``'s folder, or
    to the current directory when ``file`` is omitted (``"<string>"``). ``params`` overrides param
    values (``None``: none). ``stlc.loads("signal x\\nspec s = always (x > 0)")``."""
    if not isinstance(text, str):
        hint = "; decode bytes first, or use stlc.load(path) for a file" if isinstance(text, (bytes, bytearray)) else \
            "; for a file use stlc.load(path)"
        raise TypeError(f"text must be the spec's source as a str, got {_describe(text)}{hint}")
    if isinstance(file, os.PathLike):
        file = os.fspath(file)
    if not isinstance(file, str):
        raise TypeError(f"file must be a str (the name used in messages and for imports), got {_describe(file)}")
    overrides = _check_overrides(params, numeric=True, file=file)
    try:
        return _loads(text, file, overrides)
    except RecursionError:
        raise SpecError([Diagnostic("E103", "the spec is nested too deeply to compile", ir.Span(file),
                                    "name inner parts with 'def' to flatten it")]) from None


def _loads(text: str, file: str, overrides: dict[str, float]) -> "Document":
    sources: dict[str, str] = {file: text}
    diags = Collector()
    scope = passes.Scope()
    root = _load_module(text, file, scope, diags, sources, stack=[])
    values = passes.param_values(scope, overrides, diags, file) if root is not None else {}
    doc = Document(root, scope, values, sources, diags, overrides)
    diags.raise_if_any(SpecError, sources)
    return doc


def _load_module(text, file, scope, diags, sources, stack) -> Optional[ir.Module]:
    try:
        module = parse(text, file)
    except SpecError as exc:
        if _shows_source(file):
            diags.items.extend(exc.diagnostics)
        else:
            # Not named as a spec and not one: say so, without quoting (or even tokenising) its content.
            sources.pop(file, None)
            first = exc.diagnostics[0].span
            diags.error(exc.codes[0], f"{file} is not a spec file: it does not parse (the first error is here)",
                        ir.Span(file, first.line, first.column),
                        f"spec files are stlc source and are named *{SPEC_SUFFIX}")
        return None
    for item in module.items:
        if isinstance(item, ir.Import):
            _load_import(item, file, scope, diags, sources, [*stack, os.path.abspath(file)])
        else:
            scope.declare(item, diags)
    return module


def _load_import(item: ir.Import, file: str, scope, diags, sources, stack) -> None:
    if not item.path.endswith(SPEC_SUFFIX):
        diags.error("E222", f"cannot import '{item.path}': only spec files (*{SPEC_SUFFIX}) can be imported",
                    item.span, f"if it is a spec file, rename it to end in {SPEC_SUFFIX}" if item.path else None)
        return
    base = os.path.dirname(file) if file and not file.startswith("<") else os.getcwd()
    target = os.path.normpath(os.path.join(base, item.path))
    key = os.path.abspath(target)
    if key in stack:
        chain = " -> ".join(os.path.basename(s) for s in [*stack[stack.index(key):], key])
        diags.error("E220", f"import cycle: {chain}", item.span, "move the shared declarations into a third file")
        return
    if key in scope.__dict__.setdefault("_imported", set()):
        return  # a diamond: already loaded through another import
    scope.__dict__["_imported"].add(key)
    try:
        data = Path(target).read_bytes()
    except FileNotFoundError:
        diags.error("E221", f"cannot import '{item.path}': no such file {target}", item.span)
        return
    except OSError as exc:
        diags.error("E221", f"cannot import '{item.path}': {exc.strerror or exc} ({target})", item.span)
        return
    text, bad = _decode(data, target)
    if bad is not None:
        diags.items.append(bad)
        return
    sources[target] = text
    _load_module(text, target, scope, diags, sources, stack)


def _samples(value: Any, batch: bool = False):
    """``(float array, None)`` for a valid 1-D signal (with ``batch``, also a ``(B, N)`` batch of
    traces), else ``(None, why)`` (completing "signal 'x' ...")."""
    import numpy as np

    dims = (1, 2) if batch else (1,)
    if isinstance(value, np.ndarray) and value.dtype.kind == "f" and value.ndim == 1:
        return value.astype(float, copy=False), None      # the common case, kept cheap
    if isinstance(value, (str, bytes)):
        return None, f"is a {type(value).__name__} ({value[:20]!r}), not a sequence of numbers"
    if value is None or _is_number(value) or isinstance(value, bool):
        return None, f"is a single value ({_describe(value)}), not a sequence of samples"
    try:
        raw = np.asarray(value)
    except (ValueError, TypeError):
        return None, "is not a flat sequence of numbers (nested sequences of different lengths?)"
    except Exception as exc:   # e.g. a torch tensor that requires grad
        return None, (f"cannot be read as a numpy array ({type(value).__name__}: {exc}); for tensors or symbols "
                      f"pass backend='torch' or 'casadi'")
    if raw.ndim not in dims:
        wanted = "(N,) or a batch (B, N)" if batch else "one-dimensional"
        return None, f"must be {wanted}, got shape {raw.shape}"
    if raw.ndim == 2 and raw.shape[1] == 1 < raw.shape[0]:
        # a column vector, not a batch of one-sample traces: never guess which was meant
        return None, f"must be one-dimensional (N,) or a batch (B, N) of traces, got a column {raw.shape}"
    kind = raw.dtype.kind
    if kind in "fiub":
        return raw.astype(float, copy=False), None
    if kind in "USa":
        return None, "is not numeric"   # text, even "1.5": parsing it is the caller's business
    if kind == "c":
        return None, "is not numeric: it is complex (pass its .real or abs() explicitly)"
    if kind == "O":
        for i, v in enumerate(raw.reshape(-1)):
            if not isinstance(v, numbers.Real):
                return None, f"is not numeric at sample {i}: {_describe(v)}"
        return raw.astype(float), None
    return None, f"is not numeric (dtype {raw.dtype})"


def _length(value: Any, dims=(1,)) -> Optional[int]:
    """The length (last axis) of a signal the spec does not read (only its length counts), else ``None``."""
    import numpy as np

    try:
        return int(np.shape(value)[-1]) if np.ndim(value) in dims and not isinstance(value, (str, bytes)) else None
    except Exception:
        return None


@dataclass(frozen=True)
class SpecInfo:
    name: str
    formula: ir.Formula         # core, bounds in seconds
    signals: tuple[str, ...]    # in declaration order
    params: tuple[str, ...]
    externs: tuple[str, ...]
    horizon: float              # seconds (inf if unbounded)
    history: float              # seconds


class SignalProblem(Exception):
    """Raised by a backend's signal reader (see :meth:`Document.signal_table`): the signal
    ``is ...`` (``why`` completes "signal 'x' ..."), with its diagnostic code."""

    def __init__(self, code: str, why: str):
        super().__init__(why)
        self.code, self.why = code, why


@dataclass(frozen=True, eq=False)
class CheckedSignals(abc.Mapping):
    """What :meth:`Document.check_signals` returns: the validated signals the spec reads, as float
    numpy arrays by name (this is a read-only mapping of them), and ``n``, the trace's length in
    samples, which holds even for a spec that reads no signal (``arrays`` is then empty)."""

    arrays: Mapping[str, Any]
    n: int
    batch: tuple = ()          # (B,) when the signals are a batch of B traces

    def __getitem__(self, name: str):
        return self.arrays[name]

    def __iter__(self):
        return iter(self.arrays)

    def __len__(self) -> int:
        return len(self.arrays)


class Document:
    """A loaded spec file: its specs, signals and params, and the robustness of each spec.

    >>> doc = loads('signal x\\nspec pos = always[0, 1] (x > 0)')
    >>> doc.robustness('pos', {'x': [3.0, 2.0, 5.0]}, dt=0.5)
    array([2., 2., 5.])
    """

    def __init__(self, module, scope: passes.Scope, params: dict[str, float], sources, diags: Collector,
                 overrides: Optional[dict[str, float]] = None):
        self.module = module
        self.overrides = dict(overrides or {})
        self.scope = scope
        self.params = params
        self.sources = sources
        self.file = module.file if module is not None else "<string>"
        self._functions: dict[str, dict[str, Callable]] = {}
        self._core: dict[str, Optional[ir.Formula]] = {}
        self._info: dict[str, SpecInfo] = {}
        self._discrete: dict[tuple[str, float], ir.Formula] = {}
        self._compiled: dict[tuple[str, float], Any] = {}
        if module is not None and not diags:
            elab = passes.Elaborator(scope, params, diags)
            for name in scope.specs:
                self._core[name] = elab.spec(name)

    # ---- what the file declares
    @property
    def specs(self) -> list[str]:
        """Names of the specs the file itself declares (imports' specs are reachable by name too)."""
        own = [i.name for i in self.module.items if isinstance(i, ir.SpecDecl)]
        return own

    @property
    def all_specs(self) -> list[str]:
        return list(self.scope.specs)

    @property
    def signals(self) -> list[str]:
        return list(self.scope.signals)

    def with_params(self, **overrides: float) -> "Document":
        """The same file with some params changed (re-elaborated: interval bounds may depend on them).
        Values must be finite numbers (E214 otherwise, E203 for an unknown name)."""
        return loads(self.sources[self.file], self.file, {**self.overrides, **overrides})

    def _check_name(self, name: str) -> None:
        if not isinstance(name, str):
            raise TypeError(f"name must be the name of a spec (a str), got {_describe(name)}")
        if name not in self._core:
            raise SpecError([Diagnostic("E230", f"no spec named '{name}' in {self.file}", ir.Span(self.file),
                                        help=did_you_mean(name, self._core) or f"specs: {', '.join(self._core)}")])

    # ---- compiled forms
    def formula(self, name: str) -> ir.Formula:
        """The core formula of a spec (bounds in seconds)."""
        self._check_name(name)
        return self._core[name]  # type: ignore[return-value]

    def info(self, name: str) -> SpecInfo:
        cached = self._info.get(name)
        if cached is not None:
            return cached
        self._info[name] = info = self._make_info(name)
        return info

    def _make_info(self, name: str) -> SpecInfo:
        f = self.formula(name)
        used = passes.signals_of(f)
        used_params = passes.params_of(f)   # once: not once per declared param
        return SpecInfo(name, f, tuple(s for s in self.scope.signals if s in used),
                        tuple(p for p in self.scope.params if p in used_params),
                        tuple(sorted(passes.externs_of(f))), passes.horizon(f), passes.history(f))

    def discretised(self, name: str, dt: float) -> ir.Formula:
        """The core formula with bounds in samples of ``dt`` (raises E304 if a bound does not divide)."""
        dt = _check_dt(dt, self.file)
        key = (name, dt)
        if key in self._discrete:
            return self._discrete[key]
        diags = Collector()
        out = passes.discretise(self.formula(name), dt, diags)
        diags.raise_if_any(SpecError, self.sources)
        self._discrete[key] = out
        return out

    def compiled(self, name: str, dt: float) -> "CompiledSpec":
        """Spec ``name`` compiled for period ``dt`` (:class:`stlc.compiled.CompiledSpec`: the
        discretised shared graph, per-node horizons, what it reads), built once and cached."""
        from .compiled import compile_spec

        dt = _check_dt(dt, self.file)
        key = (name, dt)
        spec = self._compiled.get(key)
        if spec is None:
            self._check_name(name)
            spec = self._compiled[key] = compile_spec(self, name, dt)
        return spec

    def horizon(self, name: str, dt: Optional[float] = None) -> float:
        """Future horizon in seconds, or in samples if ``dt`` is given (``inf`` if unbounded)."""
        if dt is None:
            return self.info(name).horizon
        return self.compiled(name, dt).horizon

    # ---- extern functions
    def register(self, name: str, implementation: Callable, backend: str = "numpy") -> None:
        """Implement ``extern def name(...)`` for one backend (a callable on that backend's arrays)."""
        if not callable(implementation):
            raise TypeError(f"implementation must be callable, got {_describe(implementation)}")
        if not isinstance(backend, str):
            raise TypeError(f"backend must be a backend's name (a str), got {_describe(backend)}")
        if name not in self.scope.externs:
            raise SpecError([Diagnostic("E231", f"'{name}' is not declared as an extern in {self.file}",
                                        help=did_you_mean(name, self.scope.externs) or
                                        f"declare it: extern def {name}(...)")])
        self._functions.setdefault(backend, {})[name] = implementation

    def functions(self, backend: str) -> dict[str, Callable]:
        return dict(self._functions.get(backend, {}))

    # ---- evaluation
    def robustness(self, name: str, signals: Mapping[str, Any], dt: float,
                   semantics: Semantics = Standard(), backend: Optional[str] = None,
                   params: Optional[Mapping[str, Any]] = None, check_horizon: bool = True, **options):
        """Robustness of spec ``name`` at every sample of ``signals`` (sampled every ``dt`` seconds).

        ``backend`` is ``None``/``"numpy"`` (the reference monitor, returns a numpy array) or the name of
        an installed backend (``"casadi"``, ``"torch"``, ...), whose array type the signals then have.
        ``params`` overrides param values *in terms* (for a backend, they may be symbols); interval
        bounds use the document's values. With ``check_horizon`` a trace shorter than the spec's finite
        horizon is an error (E403) rather than a value computed on clipped windows.

        ``dt`` is a number of seconds (``TypeError`` otherwise, E305 if not positive and finite);
        ``semantics`` a :class:`Semantics` instance, ``None`` (standard) or the CLI's spelling
        (``"standard"``, ``"logsumexp"``, ``"logsumexp:K"``); ``params`` ``None`` or a mapping of finite
        numbers (E214 for NaN/inf, E203 for an unknown name). See :meth:`check_signals` for signals.
        """
        semantics = as_semantics(semantics)
        self._check_name(name)
        dt = _check_dt(dt, self.file)
        if type(signals) is not dict:   # a dict is the common case, kept cheap
            signals = _as_mapping(signals)
        if backend not in (None, "numpy"):
            from . import backend as backends

            return backends.robustness(backend, self, name, signals, dt, semantics=semantics, params=params,
                                       check_horizon=check_horizon, **options)
        if params is not None:
            self.param_env(params, numeric=True)   # E203/E214 before a spec's E304, as always
        # the compiled evaluator (stlc.evaluator), cached per spec, dt, semantics and params
        return self.compiled(name, dt).evaluator(semantics, params)(signals, check_horizon)

    def evaluate(self, name: str, signals: Mapping[str, Any], dt: float, semantics: Semantics = Standard(),
                 params: Optional[Mapping[str, Any]] = None, t0: float = 0.0):
        """Like :meth:`robustness` with the numpy monitor, but also returns the lowering (whose memo
        holds every sub-formula's signal) for reports such as :func:`stlc.monitor.culprit`. ``t0``,
        the time of the first sample, only sets the times that error messages name."""
        from .monitor import robustness_signal

        semantics = as_semantics(semantics)
        self._check_name(name)
        dt = _check_dt(dt, self.file)
        env = self.param_env(params, numeric=True)
        formula = self.discretised(name, dt)
        checked = self.check_signals(name, signals, dt, True)
        rho, lowering = robustness_signal(formula, checked.arrays, dt, semantics, env,
                                          self.extern_functions(name), self.sources, n=checked.n, t0=t0)
        return formula, rho, lowering

    def param_env(self, params: Optional[Mapping[str, Any]] = None, numeric: bool = False) -> dict[str, Any]:
        """The document's param values with ``params`` (``None``: none) overriding some, for terms.

        Unknown names are E203, non-finite numbers E214; ``None``, text or ``bool`` values a
        ``TypeError``. With ``numeric`` (the numpy and online monitors) every value must be a real
        number; otherwise a backend's symbols and tensors pass through."""
        env = dict(self.params)
        if params is None:
            return env
        for key, value in _check_overrides(params, numeric=numeric, file=self.file).items():
            if key not in env:
                raise SpecError([Diagnostic("E203", f"unknown param '{key}'", help=did_you_mean(key, env))])
            env[key] = value
        return env

    def extern_functions(self, name: str, backend: str = "numpy") -> dict[str, Callable]:
        """The ``backend`` implementations of the externs spec ``name`` calls (E232 if one is missing).
        Every backend asks here, so the rule and its message live in one place."""
        have = self.functions(backend)
        missing = [f for f in self.info(name).externs if f not in have]
        if missing:
            decl = self.scope.externs[missing[0]]
            raise SpecError([Diagnostic("E232", f"extern '{missing[0]}' has no {backend} implementation", decl.span,
                                        f"register one: doc.register('{missing[0]}', fn, backend='{backend}')")],
                            self.sources)
        return {f: have[f] for f in self.info(name).externs}

    def check_signals(self, name: str, signals: Mapping[str, Any], dt: float,
                      check_horizon: bool = True, batch: bool = False) -> CheckedSignals:
        """Validate numpy signals for spec ``name``: present, 1-D, numeric, same length, finite; long enough.

        Each signal is a 1-D sequence of real numbers (a list, a numpy array; integers and booleans
        read as floats, ``True`` = 1). Text, complex, date or ``None`` values, nested or ragged
        sequences are E411; NaN or inf values E412. With ``batch``, a signal may also be a ``(B, N)``
        array of ``B`` traces (every batched signal with the same ``B``; an ``(N,)`` one is shared by
        all). Returns a :class:`CheckedSignals`: a mapping of the spec's signals as float arrays, and
        the trace's length ``n`` (from every signal given, so also for a spec that reads none)."""
        import numpy as np

        dt = _check_dt(dt, self.file)

        def read(value):
            a, why = _samples(value, batch)
            if a is None:
                raise SignalProblem("E411", why)
            bad = np.argwhere(~np.isfinite(a))
            if bad.size:
                k = int(bad[0][-1])
                trace = f", trace {int(bad[0][0])}" if a.ndim == 2 else ""
                raise SignalProblem("E412", f"is not finite (NaN or inf) at sample {k}{trace} (t = {k * dt:g} s)")
            return a, a.shape[-1]

        dims = (1, 2) if batch else (1,)
        arrays, n = self.signal_table(name, signals, read, dt, check_horizon,
                                      length_of=lambda v: _length(v, dims))
        batches = {a.shape[0] for a in arrays.values() if a.ndim == 2}
        if batch:  # a spec that reads no signal still has the batch of the ones given
            batches |= {int(np.shape(v)[0]) for v in _as_mapping(signals).values() if _length(v, (2,)) is not None}
        if len(batches) > 1:
            raise TraceError([Diagnostic("E413", f"batched signals hold different numbers of traces: "
                                                 f"{sorted(batches)}", help="give every batched signal the "
                                                 "shape (B, N) with one B")])
        return CheckedSignals(arrays, n, tuple(batches))

    @staticmethod
    def signal_mapping(signals: Any) -> Mapping[str, Any]:
        """``signals`` as a mapping of signal name to samples (a pandas DataFrame gives its columns);
        a ``TypeError`` for anything else. What every backend's signals go through first."""
        return _as_mapping(signals)

    def signal_table(self, name: str, signals: Mapping[str, Any], read: Callable[[Any], tuple[Any, int]],
                     dt: float, check_horizon: bool = True, length_of: Optional[Callable[[Any], Optional[int]]] = None,
                     n: Optional[int] = None) -> tuple[dict[str, Any], int]:
        """The checks every backend shares, with one set of messages: each signal spec ``name`` reads
        is given (E410) and readable (``read(value) -> (array, samples)``, which raises
        :class:`SignalProblem` for its own E411/E412), all have one length (E413), the trace is not
        empty (E414) and, with ``check_horizon``, long enough (E403). ``length_of`` measures the
        signals the spec does not read (they still set the length of a spec that reads none); ``n``
        is the length when no signal gives one. Returns ``({signal: array}, n)``."""
        signals = _as_mapping(signals)
        diags = Collector()
        arrays: dict[str, Any] = {}
        lengths = set()
        for s in self.info(name).signals:
            if s not in signals:
                diags.error("E410", f"the trace has no signal '{s}' (spec '{name}' needs it)",
                            self.scope.signals[s].span,
                            did_you_mean(s, signals) or f"signals in the trace: {', '.join(map(str, signals)) or 'none'}")
                continue
            try:
                arrays[s], length = read(signals[s])
            except SignalProblem as problem:
                diags.error(problem.code, f"signal '{s}' {problem.why}")
                continue
            lengths.add(length)
        if len(lengths) > 1:
            diags.error("E413", f"signals have different lengths: {sorted(lengths)}")
        if length_of is not None:
            for key, v in signals.items():
                if key not in arrays:
                    other = length_of(v)
                    if other is not None:
                        lengths.add(other)
            if len(lengths) > 1 and not diags:
                diags.error("E413", f"signals have different lengths: {sorted(lengths)}")
        diags.raise_if_any(TraceError, self.sources)
        n = lengths.pop() if lengths else (1 if n is None else int(n))
        if n == 0:
            raise TraceError([Diagnostic("E414", "the trace is empty")])
        if check_horizon:
            self.check_length(name, n, dt)
        return arrays, n

    def check_length(self, name: str, n: int, dt: float) -> None:
        """E403 if ``n`` samples are fewer than spec ``name``'s finite horizon needs (every backend
        asks here, so the rule and its message live in one place)."""
        hor = self.compiled(name, dt).horizon
        if math.isfinite(hor) and n < hor + 1:
            raise TraceError([Diagnostic(
                "E403", f"the trace is too short for spec '{name}': {n} samples ({(n - 1) * dt:g} s) but its "
                        f"horizon is {hor:g} samples ({hor * dt:g} s), so {int(hor) + 1} samples are needed",
                self.scope.specs[name].span,
                "record a longer trace, or shorten the spec's intervals (in Python, check_horizon=False "
                "evaluates on clipped windows)")], self.sources)

    # ---- online monitoring (stlc.online)
    def online(self, name: str, dt: float, semantics: Semantics = Standard(), **options):
        """An incremental monitor of spec ``name`` (see :mod:`stlc.online`). ``options``: ``params``
        (a mapping of numbers, or ``None``), ``functions`` (a mapping of extern name to callable, or
        ``None``), ``realtime`` (a bool), ``intervals`` (a bool: keep what
        :meth:`~stlc.online.OnlineMonitor.pending` and ``verdicts`` need, standard semantics only)."""
        from .online import OnlineMonitor

        semantics = as_semantics(semantics)
        self._check_name(name)
        dt = _check_dt(dt, self.file)
        if "params" in options:
            self.param_env(options["params"], numeric=True)
        functions = options.get("functions")
        if functions is not None:
            if not isinstance(functions, abc.Mapping):
                raise TypeError(f"functions must be a mapping of extern name to callable (or None), "
                                f"got {_describe(functions)}")
            for key, fn in functions.items():
                if not callable(fn):
                    raise TypeError(f"functions['{key}'] must be callable, got {_describe(fn)}")
        for flag in ("realtime", "intervals", "native"):
            if flag in options and not isinstance(options[flag], bool):
                raise TypeError(f"{flag} must be True or False, got {_describe(options[flag])}")
        return OnlineMonitor(self, name, dt, semantics=semantics, **options)
