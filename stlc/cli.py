"""The ``stlc`` command line.

Exit status: 0 when every checked spec holds, 1 when one is violated, 2 on any error (a bad spec, a
bad trace, a missing backend). Errors are printed as diagnostics, never as tracebacks.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import sys
from typing import Optional, Sequence

EXIT_OK, EXIT_VIOLATED, EXIT_ERROR = 0, 1, 2
CULPRIT_CHARS = 200       # a culprit atom is printed in at most about this many characters
CORE_CHARS = 1_000_000    # and `stlc compile`'s core formula in this many (shared definitions can
                          # make it exponentially long)

# Sub-commands that live with the code they drive: (name, help, module, function). Only the module of
# the command being run is imported (it registers its own arguments), so `stlc --help` and `stlc check`
# never import numpy, casadi or mujoco through them.
_EXTENSIONS = [
    ("walk", "reduced-order walk with a push (STL-MPC or ALIP)", "stlc.loco.cli", "add_walk_parser"),
    ("sweep", "push-recovery campaign: STL-MPC vs ALIP, spider plot", "stlc.loco.cli", "add_sweep_parser"),
    ("campaign", "push-recovery campaign on Dask (reduced or Cassie): confirmed limits", "stlc.loco.cli", "add_campaign_parser"),
    ("sim", "Cassie in MuJoCo with the 2 kHz whole-body controller", "stlc.sim.cli", "add_parser"),
    ("collision", "learned leg self-collision model: generate data, train", "stlc.collision.cli", "add_parser"),
]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: same exit status as ours
        self.print_usage(sys.stderr)
        print(f"stlc: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_ERROR)


def build_parser(argv: Optional[Sequence[str]] = None) -> argparse.ArgumentParser:
    parser = _Parser(prog="stlc", description="Signal Temporal Logic specifications: check traces, compile "
                                               "to robustness expressions, and plan with them.")
    parser.add_argument("--version", action="version", version=f"stlc {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    check = sub.add_parser("check", help="monitor a recorded trace against a spec file")
    check.add_argument("spec", help="the .stl file")
    check.add_argument("trace", help="CSV with a 'time' column, or .npz with a 'time' array")
    check.add_argument("--spec", dest="names", action="append", metavar="NAME",
                       help="check only this spec (repeatable; default: every spec the file declares)")
    check.add_argument("--param", action="append", default=[], metavar="K=V", help="override a param")
    check.add_argument("--json", action="store_true", help="print a JSON report")
    check.add_argument("--signal", action="store_true", help="with --json: add the robustness at every sample")
    check.add_argument("--semantics", default="standard", help="standard (default) or logsumexp[:K]")
    check.add_argument("--backend", default="numpy", help="evaluate through this backend (cross-check)")
    check.add_argument("--online", action="store_true", help="stream the trace through the online monitor")
    check.set_defaults(run=run_check)

    comp = sub.add_parser("compile", help="print a spec's canonical core formula, signals, params and horizon")
    comp.add_argument("spec", help="the .stl file")
    comp.add_argument("--spec", dest="names", action="append", metavar="NAME",
                      help="compile only this spec (repeatable; default: every spec the file declares)")
    comp.add_argument("--dt", type=float, required=True, help="sampling period in seconds")
    comp.add_argument("--param", action="append", default=[], metavar="K=V", help="override a param")
    comp.add_argument("--dump", choices=["ir", "core", "horizon"], help="print only one stage")
    comp.add_argument("--backend", default=None, help="lower through this backend (see 'stlc backends')")
    comp.add_argument("-o", "--output", metavar="FILE",
                      help="with --backend: write the compiled artefact here; '{name}' in FILE becomes the spec's "
                           "name, and with several specs and no '{name}' each goes to STEM.NAME.SUFFIX")
    comp.add_argument("--semantics", default="standard", help="standard (default) or logsumexp[:K]")
    comp.add_argument("--samples", type=int, default=None,
                      help="with --backend: number of samples N (default: the spec's horizon + 1)")
    comp.set_defaults(run=run_compile)

    backends = sub.add_parser("backends", help="list the installed backends and what each supports")
    backends.add_argument("--json", action="store_true", help="print the list as JSON")
    backends.set_defaults(run=run_backends)

    fmt = sub.add_parser("fmt", help="print a spec file canonically")
    fmt.add_argument("files", nargs="+", metavar="FILE", help="the .stl files to format")
    fmt.add_argument("-i", "--in-place", action="store_true", help="rewrite the files")
    fmt.add_argument("--check", action="store_true", help="exit 1 if a file is not canonically formatted")
    fmt.set_defaults(run=run_fmt)

    wanted = _command(argv)
    for name, help_text, module, attr in _EXTENSIONS:
        if name == wanted and _module_exists(module):
            getattr(importlib.import_module(module), attr)(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    return parser


def _command(argv: Optional[Sequence[str]]) -> Optional[str]:
    """The sub-command named on the command line (the first word that is not an option)."""
    words = list(sys.argv[1:] if argv is None else argv)
    return next((w for w in words if not w.startswith("-")), None)


def _module_exists(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


def _version() -> str:
    from . import __version__

    return __version__


def parse_params(items: Sequence[str]) -> dict[str, float]:
    from .diagnostics import Diagnostic, SpecError

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            if not sep or not key.strip():
                raise ValueError
            out[key.strip()] = float(value)
            if not math.isfinite(out[key.strip()]):
                raise ValueError
        except ValueError:
            raise SpecError([Diagnostic("E240", f"--param expects NAME=NUMBER, got {item!r}")]) from None
    return out


def _semantics(text: str):
    from .diagnostics import Diagnostic, SpecError
    from .semantics import parse_semantics

    try:
        return parse_semantics(text)
    except ValueError as exc:
        raise SpecError([Diagnostic("E241", str(exc))]) from None


def _json_number(x: float):
    """JSON has no infinities: +-inf are written as the strings "inf" and "-inf"."""
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(x) + 0.0


def run_check(args) -> int:
    import numpy as np

    from . import load
    from .diagnostics import TraceError
    from .monitor import culprit
    from .trace import read_trace

    doc = load(args.spec, parse_params(args.param))
    semantics = _semantics(args.semantics)
    names = args.names or doc.specs
    if not names:
        from . import ir
        from .diagnostics import Diagnostic, SpecError

        raise SpecError([Diagnostic("E230", f"{args.spec} declares no spec", ir.Span(args.spec),
                                    "add 'spec NAME = ...' to the file")])
    for name in names:
        doc.formula(name)  # unknown names fail before the trace is read
    trace = read_trace(args.trace)
    for name in names:  # a NaN in a column that no checked spec reads is no error
        trace.require(doc.info(name).signals, doc.scope.signals)
    results = []
    for name in names:
        if trace.n == 1 and doc.horizon(name) > 0:
            # One row defines no sampling period, and no future at all.
            from . import ir
            from .diagnostics import Diagnostic

            raise TraceError([Diagnostic("E403", f"the trace has a single sample but spec '{name}' looks "
                                                 f"{doc.horizon(name):g} s ahead", ir.Span(args.trace),
                                         "record a longer trace")])
        # Every column but those with a NaN that the spec does not read (they may); the clock gives
        # the length of a trace for a spec that reads no column.
        used = doc.info(name).signals
        signals = {s: a for s, a in trace.signals.items() if s in used or s not in trace.non_finite} \
            or {"time": trace.time}
        result = {"spec": name}
        if args.online:
            from .online import stream_signal

            rho = stream_signal(doc, name, signals, trace.dt, semantics)
            lowering = None
        elif args.backend != "numpy":
            from .backend import robustness

            # numeric signals: the backend gets them after the numpy monitor's own checks
            rho = np.asarray(robustness(args.backend, doc, name, signals, trace.dt, semantics=semantics),
                             dtype=float).reshape(-1)
            lowering = None
        else:
            formula, rho, lowering = doc.evaluate(name, signals, trace.dt, semantics, t0=trace.t0)
        r0 = float(rho[0]) + 0.0
        result.update(robustness=r0, satisfied=bool(r0 >= 0))
        if lowering is not None and semantics.exact:
            c = culprit(formula, 0, lowering)
            if c is not None:
                from .printer import print_formula

                result["culprit"] = {"formula": print_formula(c.node, trace.dt, limit=CULPRIT_CHARS),
                                     "time": c.time(trace.dt, trace.t0), "file": c.node.span.file,
                                     "robustness": _json_number(c.value),
                                     "line": c.node.span.line, "column": c.node.span.column,
                                     "text": c.describe(trace.dt, trace.t0, limit=CULPRIT_CHARS)}
        if args.signal:
            result["signal"] = [_json_number(v) for v in rho]
        results.append(result)

    if args.json:
        report = {"spec_file": args.spec, "trace": args.trace, "dt": trace.dt, "samples": trace.n,
                  "semantics": str(semantics), "backend": "online" if args.online else args.backend,
                  "results": [{**r, "robustness": _json_number(r["robustness"])} for r in results]}
        print(json.dumps(report, indent=2))
    else:
        width = max(len(r["spec"]) for r in results)
        for r in results:
            verdict = "satisfied" if r["satisfied"] else "VIOLATED"
            print(f"{r['spec']:<{width}}  robustness {r['robustness']:+.6g} at t = 0  {verdict}")
            if "culprit" in r:
                c = r["culprit"]
                where = f"{c['file']}:{c['line']}:{c['column']}: " if c["line"] else ""
                print(f"{'':<{width}}  decided by {where}{c['text']}")
    return EXIT_OK if all(r["satisfied"] for r in results) else EXIT_VIOLATED


def run_compile(args) -> int:
    from . import load
    from .printer import print_formula

    doc = load(args.spec, parse_params(args.param))
    names = args.names or doc.specs
    if args.backend:
        return compile_to_file(doc, names, args)
    for name in names:
        info = doc.info(name)
        discrete = doc.discretised(name, args.dt)
        hor = doc.horizon(name, args.dt)
        if args.dump == "ir":
            print(f"{name}: {discrete!r}")
            continue
        if args.dump == "core":
            print(f"spec {name} = {print_formula(info.formula, limit=CORE_CHARS)}")
            continue
        if args.dump == "horizon":
            print(f"{name}: {_seconds(info.horizon)} s, {_samples(hor)} samples")
            continue
        print(f"spec {name} = {print_formula(info.formula, limit=CORE_CHARS)}")
        print(f"  signals: {', '.join(info.signals) or '(none)'}")
        params = ", ".join(f"{p} = {doc.params[p]:g}" for p in info.params)
        print(f"  params:  {params or '(none)'}")
        if info.externs:
            print(f"  externs: {', '.join(info.externs)}")
        print(f"  horizon: {_seconds(info.horizon)} s = {_samples(hor)} samples at dt = {args.dt:g} s")
        if info.history:
            print(f"  history: {_seconds(info.history)} s (past operators look back this far)")
    return EXIT_OK


def run_backends(args) -> int:
    import json
    from importlib.metadata import PackageNotFoundError, version

    from .backend import REGISTRY, get_backend
    from .diagnostics import BackendError

    rows = []
    eps = REGISTRY.entry_points()
    for name in REGISTRY.names():
        dist = "stlc" if name == "numpy" else (eps[name].dist.name if eps[name].dist else "?")
        try:
            ver = version(dist)
        except PackageNotFoundError:
            ver = "?"
        try:
            b = get_backend(name)
            rows.append({"name": name, "distribution": f"{dist} {ver}", "ok": True, "description": b.description,
                         "semantics": list(b.semantics), "encodings": list(b.encodings),
                         "unsupported": dict(b.unsupported)})
        except BackendError as exc:
            rows.append({"name": name, "distribution": f"{dist} {ver}", "ok": False,
                         "error": exc.diagnostics[0].message})
    if args.json:
        print(json.dumps({"backends": rows}, indent=2))
        return 0
    for r in rows:
        if not r["ok"]:
            print(f"{r['name']:<8} {r['distribution']:<22} NOT USABLE: {r['error']}")
            continue
        print(f"{r['name']:<8} {r['distribution']:<22} {r['description']}")
        print(f"{'':<8} semantics: {', '.join(r['semantics'])};  encodings: {', '.join(r['encodings'])}")
        for node, why in r["unsupported"].items():
            print(f"{'':<8} unsupported: {node} ({why})")
    return 0


def compile_to_file(doc, names, args) -> int:
    """``stlc compile --backend NAME -o FILE``: ask the backend to build and save an artefact."""
    from .backend import get_backend
    from .diagnostics import BackendError, Diagnostic
    from .outputs import writable_file

    backend = get_backend(args.backend)
    build = getattr(backend, "compile", None)
    if build is None:
        raise BackendError([Diagnostic("E503", f"backend '{args.backend}' cannot write compiled artefacts",
                                       help="use the casadi backend: stlc compile --backend casadi -o spec.casadi")])
    outputs = [output_path(args.output, name, len(names) > 1) for name in names]
    for out in outputs:
        if out is not None:
            writable_file(out, "-o")
    for name, out in zip(names, outputs):
        print(build(doc, name, args.dt, samples=args.samples, semantics=_semantics(args.semantics), output=out))
    return 0


def output_path(output: Optional[str], name: str, several: bool) -> Optional[str]:
    """Where ``-o OUTPUT`` writes spec ``name``: ``{name}`` in OUTPUT is replaced by the spec's name;
    with several specs and no ``{name}``, each spec goes to ``STEM.NAME.SUFFIX`` beside OUTPUT
    (``-o spec.casadi`` writes ``spec.safe.casadi``, ``spec.reach.casadi``, ...), never one file
    overwritten by the next."""
    if output is None:
        return None
    if "{name}" in output:
        return output.replace("{name}", name)
    if not several:
        return output
    stem, dot, suffix = output.rpartition(".")
    if not dot or "/" in suffix:
        return f"{output}.{name}"
    return f"{stem}.{name}.{suffix}"


def _seconds(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:g}"


def _samples(x: float) -> str:
    return "inf" if math.isinf(x) else str(int(x))


def run_fmt(args) -> int:
    from pathlib import Path

    from .document import read_spec_file
    from .printer import format_source

    status = EXIT_OK
    for file in args.files:
        text = read_spec_file(file)
        out = format_source(text, file)
        if args.check:
            if out != text:
                print(f"{file}: not canonically formatted")
                status = EXIT_VIOLATED
        elif args.in_place:
            if out != text:
                Path(file).write_text(out)
        else:
            sys.stdout.write(out)
    return status


def main(argv: Optional[Sequence[str]] = None) -> int:
    from .diagnostics import StlcError

    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return EXIT_ERROR
    try:
        return int(args.run(args) or 0)
    except StlcError as exc:
        print(exc.render(), file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("stlc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK
    except MemoryError:
        print("stlc: error: out of memory (the spec or the trace is too large for this machine)", file=sys.stderr)
        return EXIT_ERROR
    except Exception as exc:  # a bug in stlc, not in the input: say so, without a wall of traceback
        import os
        import traceback

        if os.environ.get("STLC_DEBUG"):
            traceback.print_exc()
        where = traceback.extract_tb(exc.__traceback__)[-1]
        print(f"stlc: internal error: {type(exc).__name__}: {exc} (at {os.path.basename(where.filename)}:"
              f"{where.lineno}); please report it with the command and its input, and set STLC_DEBUG=1 "
              f"for the traceback", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
