r"""The online monitor's per-sample program compiled to C: a CPython extension generated per spec.

``OnlineMonitor(..., native=True)`` (``doc.online(name, dt, native=True)``). Why: the generated Python
program (:mod:`stlc.online.codegen`) costs 60-170 bytecodes a sample, 0.7-1.8 us on a 2 GHz core, half
of it fixed (the call, the time check, the dict read, the result); the Rust monitors do a whole update
in ~0.5 us (``bench/online.py --peers-only``). The same program as C, one ``METH_FASTCALL`` method,
leaves the call, the dict read and the result list.

What it is. The same stream nodes in the same order, the same float operations (C doubles are the
IEEE binary64 of Python floats, and the source is built with ``-ffp-contract=off`` so no multiply-add is
fused): the values are bit-identical to the Python program's and so to :mod:`stlc.monitor`'s (tested).
Windows, delay lines and connectives run in C on C arrays, ``f until[0, b] g`` (the block scheme of
:func:`stlc.online.until.until_window`) in C on its op's own closure state; ``until[a, b]`` with
``a > 0``, ``since``, the realtime windows and externs stay the Python objects they are and are
called from C (their state lives in those objects).

``update_many`` runs the same fast path in one C loop over the block (no numpy blocks, no call per
sample), feeding a sample it hands over to ``update``. ``finish`` is C too (:meth:`NativeProgram.finish`:
each node's owed tail from the kernel's arrays, as :meth:`OnlineMonitor._finish` computes it) unless
the spec has an operator the C calls. Only the *fast path* is C: a sample on the time grid (or
``t = None``; the first stamp sets ``t_0`` in C when it is a float or an int), every signal a finite
number (below), no predicate NaN, the monitor not finished. Anything else -- every error, a numpy
scalar as the first stamp -- copies the state into the Python program (:c:func:`to_py`), runs the
Python ``update`` on the sample, and takes the state back (:c:func:`from_py`), so errors, messages and
corner cases are the Python program's own. The C side owns the state while it runs: the Python
closures' cells and lists are a copy, written when the C side has moved (``dirty``) and before any
Python code of the monitor reads them (a Python ``finish``, whole-trace runs, ``buffer_sizes``).

A monitor starts from the kernel's own fresh state (``Kernel(keys, externs, binder)``: what the Python
program's factory starts from). The Python program (closures, operator objects, the cells the state is
copied through) is built only when first needed -- the kernel calls ``binder``, which builds it and
attaches it with ``Kernel.bind`` -- so a stream that never hands a sample over never builds it: a
monitor costs ~20 us to construct (~0.1 ms with the program). A spec whose C calls Python operators
(``since``, ``until[a > 0, b]``, realtime windows) builds and binds it at once.

Values (and time stamps) are read as C doubles, ``float(v)``, as the offline monitor reads a trace:
``float``, ``int`` and numpy's scalars (so a ``numpy.float32`` signal is float64 arithmetic here, float32
in the Python program's); any other type takes the Python program every sample.

Cost: a C compiler and Python's headers at run time (``sysconfig``; none -> the Python program, with a
warning); the first monitor of a spec compiles ~10-60 kB of C, cached under ``$STLC_CACHE_DIR/online``
(default ``~/.cache/stlc``) by the source's hash.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import sysconfig
import tempfile
from typing import Optional

from .. import ir
from ..ccache import CompileError, cached_library, c_compiler
from .compiler import BUILTIN_CALLS
from .terms import is_literal
from .windows import InlineWindow

__all__ = ["unsupported", "NativeProgram", "load_kernel", "attach"]

_CFLAGS = ("-O2", "-ffp-contract=off", "-fno-strict-aliasing")


def unsupported(comp, intervals: bool) -> Optional[str]:
    """Why the spec cannot run natively (``None``: it can)."""
    if not comp.sem.exact:
        return f"the {comp.sem.semantics} semantics' connectives are Python helpers"
    if intervals:
        return "interval robustness (intervals=True) records values in Python every sample"
    return None


def _c_literal(code: str) -> str:
    """A Python literal of the generated program (:func:`stlc.online.terms.literal`) as C."""
    return {"INF": "INFINITY", "(-INF)": "(-INFINITY)", "NAN": "NAN"}.get(code, code)


class NativeProgram:
    """C source of the extension module for one :class:`~stlc.online.compiler.Compiler`."""

    def __init__(self, comp, dt: float, off_grid: float):
        self.comp = comp
        self.dt = repr(float(dt))
        self.off = repr(float(off_grid))
        self.windows = [n for n in comp.order if isinstance(n.op, InlineWindow)]
        self.untils = [n for n in comp.order if _block_until(comp, n)]
        self.pushes = [n for n in comp.order if n.op is not None and not isinstance(n.op, InlineWindow)
                       and n not in self.untils]
        self.delays = list(comp.delay_names.items())      # ((child index, d), ring name)
        # the ns names of the extern callables, one per call site, in the order of the term lines
        self.externs = [f"_ext_{t.func}" for t, _ in comp.term_nodes
                        if isinstance(t, ir.Call) and t.func not in BUILTIN_CALLS]
        self.doubles: set[str] = set()
        self._calls = 0

    # ---- expressions
    def code(self, py: str) -> str:
        """A child's code in the generated Python (a local or a literal) as C."""
        if py.isidentifier() and py not in ("INF", "NAN"):
            self.doubles.add(py)
            return py
        return _c_literal(py)

    def term(self, node: ir.Node, var: str) -> str:
        """``var = ...`` for one term node, the float operations of :meth:`Compiler.term`."""
        comp = self.comp
        kid = [self.code(comp.terms[c]) for c in node.children() if c in comp.terms]
        if isinstance(node, ir.Neg):
            expr = f"-{kid[0]}"
        elif isinstance(node, ir.BinOp):
            x, y = self.code(comp.terms[node.lhs]), self.code(comp.terms[node.rhs])
            if node.op == "/":
                lit = comp.terms[node.rhs]
                if is_literal(lit) and float(eval(lit, dict(comp.ns))) != 0:
                    expr = f"{x} / {y}"
                else:
                    expr = f"({y} != 0.0 ? {x} / {y} : NAN)"
            else:
                expr = f"{x} {node.op} {y}"
        elif isinstance(node, ir.Pow):
            x = self.code(comp.terms[node.base])
            k = node.exponent
            expr = "1.0" if k == 0 else (x if k == 1 else (f"{x} * {x}" if k == 2 else f"stlc_pow({x}, {k})"))
        elif isinstance(node, ir.Call):
            if node.func == "abs":
                expr = f"fabs({kid[0]})"
            elif node.func == "sqrt":
                expr = f"({kid[0]} >= 0.0 ? sqrt({kid[0]}) : NAN)"
            elif node.func in ("min", "max"):
                args = [self.code(comp.terms[a]) for a in node.args]
                expr = args[0]
                for a in args[1:]:
                    expr = f"stlc_f{node.func}({expr}, {a})"
            else:
                args = [self.code(comp.terms[a]) for a in node.args]
                k = self._calls
                self._calls += 1
                return (f"if (call_float(self->ext[{k}], (double[]){{{', '.join(args)}}}, {len(args)}, "
                        f"&{var}) < 0) goto slow_clear;")
        else:  # pragma: no cover - the Python program has the same cases
            raise TypeError(f"no native rule for {type(node).__name__}")
        return f"{var} = {expr};"

    # ---- one sample (the warm body of codegen.Program.body: its guards are cheap in C)
    def body(self) -> tuple[list[str], list[str]]:
        """(pure lines: terms and the NaN check, which may still hand the sample over; state lines)."""
        comp = self.comp
        nodes = {var: node for node, var in comp.term_nodes}
        pure = []
        for line in comp.term_lines:
            var, expr = line.split(" = ", 1)
            self.doubles.add(var)
            pure.append(self.term(nodes[var], var) if var in nodes else f"{var} = {_c_literal(expr)};")
        checked = [self.code(p) for p in comp.predicates if p not in comp.nan_free]
        if checked:
            pure.append(f"if (isnan({' + '.join(checked)})) goto slow;")
        lines = []
        moduli = sorted({d for (_, d) in comp.delay_names})
        lines += [f"const long long m{d} = j % {d};" for d in moduli]
        ring_index = {key: i for i, (key, _) in enumerate(self.delays)}
        emitted: set = set()
        win_index = {n.index: i for i, n in enumerate(self.windows)}
        until_index = {n.index: i for i, n in enumerate(self.untils)}
        push_index = {n.index: i for i, n in enumerate(self.pushes)}

        def aligned(child, target: int) -> str:
            d = target - child.latency
            if d == 0:
                return self.code(child.var)
            key = (child.index, d)
            var = f"{child.var}_d{d}"
            if key not in emitted:
                emitted.add(key)
                self.doubles.add(var)
                r = ring_index[key]
                lines.append(f"if (j >= {child.latency}) {{ {var} = self->dl[{r}][m{d}]; "
                             f"self->dl[{r}][m{d}] = {self.code(child.var)}; }}")
            return var

        for n in comp.order:
            if n.kind in ("pred", "const"):
                continue
            args = [aligned(c, n.in_latency) for c in n.children]
            v = n.var
            self.doubles.add(v)
            if n.kind == "not":
                body = [f"{v} = -{args[0]};"]
            elif n.kind in ("and", "or"):
                cmp = "<" if n.kind == "and" else ">"
                body = [f"{v} = {args[0]};"] + [f"if ({a} {cmp} {v}) {v} = {a};" for a in args[1:]]
            elif n.kind == "iff":
                body = [f"{v} = ({args[0]} == {args[1]}) ? 0.0 : -fabs({args[0]} - {args[1]});"]
            elif isinstance(n.op, InlineWindow):
                body = self.window(win_index[n.index], n.op, args[0], v)
            elif n.index in until_index:
                body = [f"until_push(&self->until[{until_index[n.index]}], {args[0]}, {args[1]}, &{v});"]
            else:
                k = push_index[n.index]
                body = [f"if (call_float(self->push[{k}], (double[]){{{', '.join(args)}}}, {len(args)}, "
                        f"&{v}) < 0) return -1;"]
            if n.in_latency > 0:
                lines.append(f"if (j >= {n.in_latency}) {{")
                lines += ["    " + b for b in body]
                lines.append("}")
            else:
                lines += body
        return pure, lines

    def window(self, i: int, op: InlineWindow, x: str, out: str) -> list[str]:
        """:meth:`InlineWindow.lines` in C: :c:func:`window_push` on the window's struct (its constant
        arguments let the compiler specialise it inline)."""
        return [f"{out} = window_push(&self->win[{i}], {x}, {op.a}, {op.L}, {int(op.is_min)}, "
                f"{int(bool(op.delay_ring))});"]

    # ---- the end of the trace (OnlineMonitor._finish on the kernel's arrays)
    def finish(self) -> tuple[list[str], int]:
        """(C lines, arena size in doubles) of ``finish``: :meth:`OnlineMonitor._finish` node by node.

        With ``n`` samples fed, node ``v`` owes the values of samples ``max(0, n - latency_v) .. n - 1``
        (``min(n, latency_v)`` of them). Its aligned inputs are a child's owed values, preceded by the
        ones still in its delay ring (pushed at updates ``n - held .. n - 1``); a window pushes them and
        then clips at the end, a connective combines them elementwise. Every buffer is a slice of one
        arena whose size is fixed by the latencies (not by ``n``)."""
        comp = self.comp
        if self.pushes:   # a Python operator's tail is Python: the kernel's finish hands over at once
            return [], 0
        ring_index = {key: i for i, (key, _) in enumerate(self.delays)}
        win_index = {n.index: i for i, n in enumerate(self.windows)}
        until_index = {n.index: i for i, n in enumerate(self.untils)}
        rest: dict[int, tuple[str, str]] = {}
        lines, size = [], 0

        def buffer(name: str, cap: int) -> None:
            nonlocal size
            lines.append(f"double *{name} = A + {size}; long long {name}n = 0;")
            size += cap + 1

        for node in comp.order:
            if node.kind in ("pred", "const"):
                rest[node.index] = ("A", "0")
                continue
            lin, v = node.in_latency, f"r{node.index}"
            ins = []
            for k, c in enumerate(node.children):
                d = lin - c.latency
                ptr, cnt = rest[c.index]
                if d:
                    g = f"g{node.index}_{k}"
                    buffer(g, lin)
                    held = f"(POS(n - {c.latency}) - POS(n - {lin}))"
                    lines.append(f"{g}n = gather(self->dl[{ring_index[(c.index, d)]}], {d}, n - {held}, n, "
                                 f"{ptr}, {cnt}, {g});")
                    ptr, cnt = g, f"{g}n"
                ins.append((ptr, cnt))
            buffer(v, node.latency)
            m = ins[0][1]
            if node.kind in ("not", "and", "or", "iff"):
                lines.append(f"{v}n = {m};")
            if node.kind == "not":
                lines.append(f"for (long long i = 0; i < {m}; i++) {v}[i] = -{ins[0][0]}[i];")
            elif node.kind in ("and", "or"):   # the update body's comparisons, in its order
                cmp = "<" if node.kind == "and" else ">"
                body = [f"double x = {ins[0][0]}[i];"] + [f"if ({p}[i] {cmp} x) x = {p}[i];" for p, _ in ins[1:]]
                lines.append(f"for (long long i = 0; i < {m}; i++) {{ {' '.join(body)} {v}[i] = x; }}")
            elif node.kind == "iff":
                x, y = ins[0][0] + "[i]", ins[1][0] + "[i]"
                lines.append(f"for (long long i = 0; i < {m}; i++) {v}[i] = ({x} == {y}) ? 0.0 : -fabs({x} - {y});")
            elif node.index in win_index:
                op = node.op
                scratch = f"w{node.index}"
                buffer(scratch, 2 * op.L + 1)
                lines.append(f"{v}n = window_finish(&self->win[{win_index[node.index]}], {ins[0][0]}, {m}, "
                             f"POS(n - {lin}), {op.a}, {op.b}, {op.L}, {int(op.is_min)}, {int(op.future)}, "
                             f"{int(bool(op.delay_ring))}, {v}, {scratch});")
            else:   # a C until (a Python op makes finish return None before this runs)
                lines.append(f"{v}n = until_finish(&self->until[{until_index[node.index]}], {ins[0][0]}, "
                             f"{ins[1][0]}, {m}, {v});")
            lines.append(f"if ({v}n > {node.latency}) goto bad;")
            rest[node.index] = (v, f"{v}n")
        top = comp.top
        ptr, cnt = rest[top.index]
        lines.append(f"values = {ptr}; count = {cnt};")
        return lines, size

    # ---- the module
    def source(self) -> str:
        """The module's C source, its name left as ``@MODNAME@`` (the name is the source's hash)."""
        comp = self.comp
        self.doubles, self._calls = set(), 0
        pure, state = self.body()
        sv = [comp.signal_vars[s] for s in comp.signals]
        self.doubles.update(sv)
        lat = comp.top.latency
        top = self.code(comp.top.var)
        latdt = repr(lat * float(self.dt))
        loads = [f"{v} = in[{i}];" for i, v in enumerate(sv)]
        decl = sorted(self.doubles - {"INF", "NAN"})
        declare = [f"double {', '.join(d + ' = 0.0' for d in decl)};"] if decl else []
        sizes = ", ".join(str(n.op.L) for n in self.windows) or "0"
        dsizes = ", ".join(str(n.op.a if n.op.delay_ring else 0) for n in self.windows) or "0"
        wmins = ", ".join(str(int(n.op.is_min)) for n in self.windows) or "0"
        rsizes = ", ".join(str(d) for (_, d), _ in self.delays) or "0"
        grid = f"tv - *tk - {latdt}" if lat else "tv - *tk"
        sample = ["    " + ln for ln in [*declare, *loads, *pure, *state]]
        fin, arena = self.finish()
        values = {
            "NW": str(len(self.windows)), "ND": str(len(self.delays)),
            "NU": str(len(self.untils)), "USIZES": ", ".join(str(n.op.bound) for n in self.untils) or "0",
            "NP": str(len(self.pushes)), "NE": str(len(self.externs)), "NS": str(len(sv)),
            "WSIZES": sizes, "WDELAYS": dsizes, "WMINS": wmins, "RSIZES": rsizes, "LAT": str(lat), "DT": self.dt,
            "OFF": self.off, "GRID": grid, "TOP": top,
            "SAMPLE": "\n".join(sample),
            "FINISH": "\n".join("    " + ln for ln in fin), "ARENA": str(arena),
        }
        src = _TEMPLATE
        for k, v in values.items():
            src = src.replace(f"@{k}@", v)
        return src


def _compiler() -> Optional[tuple[str, str]]:
    """(the C compiler, Python's include directory), or None without either."""
    include = sysconfig.get_paths().get("include")
    cc = c_compiler()
    if cc is None or not include or not os.path.exists(os.path.join(include, "Python.h")):
        return None
    return cc, include


_loaded: dict[str, object] = {}


def load_kernel(source: str) -> tuple[Optional[object], str]:
    """Compile (or take from the cache, :func:`stlc.ccache.cached_library`) and import the module of
    ``source`` (:meth:`NativeProgram.source`); returns ``(module, "")`` or ``(None, why)``."""
    found = _compiler()
    if found is None:
        return None, "no C compiler or Python headers (Python.h) on this machine"
    modname = "_stlc_online_" + hashlib.sha256(source.encode()).hexdigest()[:16]
    if modname in _loaded:
        return _loaded[modname], ""
    try:
        with tempfile.TemporaryDirectory() as tmp:
            src = os.path.join(tmp, modname + ".c")
            with open(src, "w") as fh:
                fh.write(source.replace("@MODNAME@", modname))
            path = cached_library(src, modname, (*_CFLAGS, f"-I{found[1]}"), sub="online",
                                  suffix=importlib.machinery.EXTENSION_SUFFIXES[0], salt=sys.version,
                                  announce="compiling an online monitor to C (native=True; first use of this "
                                           "spec, 1-2 s)", timeout=300)
    except (CompileError, OSError) as exc:
        return None, f"compiling the native monitor failed ({exc})"
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    _loaded[modname] = module
    return module, ""


class _Plan:
    """What attaching a kernel needs of one generated program (the same for every monitor whose
    Python source it is, so computed once): the module, where each state name's cell sits among
    the closures (``(closure, cell)`` positions), and the indices of the nodes the C runs."""

    def __init__(self, module, prog: "NativeProgram", closures):
        where = {}
        for i, fn in enumerate(closures):
            for k, name in enumerate(fn.__code__.co_freevars):
                where.setdefault(name, (i, k))
        self.module = module
        self.main = tuple(where[name] for name in ("j", "t0", "t_prev", "halt", "closed"))
        self.windows = tuple((n.index, tuple(where[f"_w{n.index}{s}"] for s in ("p", "r", "c", "q", "dp")))
                             for n in prog.windows)
        self.untils = tuple(n.index for n in prog.untils)
        self.pushes = tuple(n.index for n in prog.pushes)
        self.delays = tuple(name for _, name in prog.delays)
        self.externs = tuple(prog.externs)


_by_program: dict[str, _Plan] = {}


def attach(mon, program, binder):
    """The native kernel of ``mon``, or ``(None, why)``. ``program()`` builds the monitor's Python
    program (its ``(ns, closures)``). The module and its plan are looked up by the program's source
    (``mon._source``, which the C source is a function of), so a second monitor of a spec neither writes
    nor hashes C. Where the C calls no Python operator, the kernel starts from its own fresh state and
    the Python program is built only when first needed (``binder()``, which calls :func:`bind`: a
    hand-over, a Python ``finish``), so a monitor that never hands over never builds it (~20 us to
    attach instead of ~0.1-0.2 ms)."""
    plan = _by_program.get(mon._source)
    built = None
    comp = mon._comp
    if plan is None:
        built = program()   # the first monitor of a spec: its closures say where each state cell is
        comp = mon._comp
        prog = NativeProgram(comp, mon.dt, mon.dt * _tolerance())
        module, why = load_kernel(prog.source())
        if module is None:
            return None, why
        plan = _by_program[mon._source] = _Plan(module, prog, built[1])
    lazy = built is None and not plan.pushes
    kernel = plan.module.Kernel(tuple(comp.signals), tuple(comp.ns[name] for name in plan.externs),
                                binder if lazy else None)
    if not lazy:
        bind(kernel, mon, *(built or program()))
    return kernel, ""


def bind(kernel, mon, ns, closures) -> None:
    """Attach the Python program ``(ns, closures)`` of ``mon`` (on its operators, ``mon._comp``) to its
    ``kernel``: the cells and lists the state is copied through, and the Python operators the C calls."""
    plan = _by_program[mon._source]
    comp = mon._comp

    def cell(at):
        return closures[at[0]].__closure__[at[1]]

    order = comp.order
    wins = [order[i].op for i, _ in plan.windows]
    update, step, state = closures[0], closures[1], closures[4]
    kernel.bind(
        update, step, state,
        tuple(cell(at) for at in plan.main),
        tuple(tuple(cell(at) for at in ats) for _, ats in plan.windows),
        tuple(op.suf for op in wins), tuple(op.delay_ring for op in wins),
        tuple(mon._delays[name] for name in plan.delays),
        tuple(_until_cells(order[i].op.push) for i in plan.untils),
        tuple(order[i].op.push for i in plan.pushes))


_UNTIL_STATE = ("P", "Fp", "prev_s", "prev_f", "pos", "cur_f", "cur_g")


def _until_cells(push) -> tuple:
    cells = dict(zip(push.__code__.co_freevars, push.__closure__ or ()))
    return tuple(cells[name] for name in _UNTIL_STATE)


def _block_until(comp, node) -> bool:
    """``f until[0, b] g`` as :func:`stlc.online.until.until_window` (standard, not realtime): run in C
    on the op's own closure state (the cells ``_UNTIL_STATE``); any other until is called."""
    f = node.formula
    return (isinstance(f, ir.Until) and node.op is not None and not comp.realtime and comp.sem.exact
            and int(f.interval.lo) == 0 and set(_UNTIL_STATE) <= set(node.op.push.__code__.co_freevars))


def _tolerance() -> float:
    from ..trace import TIME_TOLERANCE
    return TIME_TOLERANCE


_TEMPLATE = r"""
/* The native online monitor of one spec (generated by stlc.online.native; see its docstring). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define NW @NW@
#define ND @ND@
#define NP @NP@
#define NU @NU@
#define NE @NE@
#define NS @NS@
#define LAT @LAT@LL

static const long long WSIZE[] = {@WSIZES@};
static const long long WDELAY[] = {@WDELAYS@};
static const int WMIN[] = {@WMINS@};
static const long long RSIZE[] = {@RSIZES@};
static const long long USIZE[] = {@USIZES@};

typedef struct {
    long long p, dp;
    double r;
    double *c, *q, *s, *D;             /* current block, previous block, suffix extrema, delay ring */
    double *A, *B;                      /* the two block buffers c and q point into */
    PyObject *lc, *lq;                  /* the Python lists that hold c and q (swapped with them) */
    PyObject *cell[5];                  /* p, r, c, q, dp */
    PyObject *ls, *lD;
} Window;

typedef struct {                        /* f until[0, L-1] g: stlc.online.until.until_window's state */
    long long L, n, pos;                /* block length; inputs in the current block; the next read */
    int have_prev;
    double P, Fp;                       /* prefix until and min f of the current block */
    double *cf, *cg, *ps, *pf;          /* the current block's f and g; the previous block's S and F */
    PyObject *cell[7];                  /* P, Fp, prev_s, prev_f, pos, cur_f, cur_g */
} Until;

typedef struct {
    PyObject_HEAD
    long long j;
    double t0;
    PyObject *t_prev;
    int halt, closed, dirty;
    int depth;                          /* > 0: the Python program holds the state (to_py .. from_py) */
    int bound;                          /* the Python program exists (bind), else binder() builds it */
    PyObject *binder;
    PyObject *py_update, *py_step, *py_state;
    PyObject *key[NS > 0 ? NS : 1];
    PyObject *cell[5];                  /* j, t0, t_prev, halt, closed */
    Window win[NW > 0 ? NW : 1];
    Until until[NU > 0 ? NU : 1];
    double *dl[ND > 0 ? ND : 1];
    PyObject *ldl[ND > 0 ? ND : 1];
    PyObject *push[NP > 0 ? NP : 1];
    PyObject *ext[NE > 0 ? NE : 1];
} Kernel;

static inline double stlc_fmin(double x, double y) { return x <= y ? x : (y < x ? y : NAN); }
static inline double stlc_fmax(double x, double y) { return x >= y ? x : (y > x ? y : NAN); }

static double ipow_pos(double x, long long k) {   /* stlc.lowering.integer_power */
    double result = 0.0; int have = 0;
    while (k) {
        if (k & 1) { result = have ? result * x : x; have = 1; }
        k >>= 1;
        if (k) x = x * x;
    }
    return have ? result : 1.0;
}
static inline double stlc_pow(double x, long long k) {
    if (k >= 0) return ipow_pos(x, k);
    double p = ipow_pos(x, -k);
    return p != 0.0 ? 1.0 / p : NAN;
}

static void suffix(const double *src, double *dst, long long n, int is_min) {
    double m = is_min ? INFINITY : -INFINITY;
    for (long long i = n - 1; i >= 0; i--) {
        double v = src[i];
        if (is_min ? v < m : v > m) m = v;
        dst[i] = m;
    }
}

/* until_window's push (stlc/online/until.py), the same comparisons in the same order; *out is NaN
   while no block is complete (the Python op returns None then, and nothing reads it) */
static void until_push(Until *u, double f, double g, double *out) {
    double t = g < u->Fp ? g : u->Fp;
    if (t > u->P) u->P = t;
    if (f < u->Fp) u->Fp = f;
    u->cf[u->n] = f;
    u->cg[u->n] = g;
    u->n += 1;
    if (u->n == u->L) {   /* close the block: S(k) = max(g, min(f, S(k+1))), F(k) = min f[k..] */
        double sv = -INFINITY, fm = INFINITY;
        for (long long i = u->L - 1; i >= 0; i--) {
            double fi = u->cf[i], gi = u->cg[i];
            double tt = fi < sv ? fi : sv;
            sv = gi > tt ? gi : tt;
            if (fi < fm) fm = fi;
            u->ps[i] = sv;
            u->pf[i] = fm;
        }
        u->have_prev = 1;
        u->n = 0;
        u->P = -INFINITY;
        u->Fp = INFINITY;
        u->pos = 1;
        *out = u->ps[0];
        return;
    }
    if (!u->have_prev) { *out = NAN; return; }
    long long p = u->pos;
    u->pos = p + 1;
    t = u->pf[p];
    if (u->P < t) t = u->P;
    double sp = u->ps[p];
    *out = sp > t ? sp : t;
}

static inline void swap_blocks(Window *w) {
    double *t = w->c; w->c = w->q; w->q = t;
    PyObject *o = w->lc; w->lc = w->lq; w->lq = o;
}

/* ---- finish: the values still owed at the end of the trace (OnlineMonitor._finish, in C) */
#define POS(x) ((x) > 0 ? (x) : 0)

/* the ring's entries written at updates lo .. hi-1 (slot i mod d), then rest[0 .. nrest-1], into out */
static long long gather(const double *ring, long long d, long long lo, long long hi, const double *rest,
                        long long nrest, double *out) {
    long long k = 0;
    for (long long i = lo; i < hi; i++) out[k++] = ring[i % d];
    for (long long i = 0; i < nrest; i++) out[k++] = rest[i];
    return k;
}

/* one input of an InlineWindow (its generated per-sample lines): through the past window's delay ring
   (ring), into the current block; the sliding extremum min(S[p+1], r), or S[0] when the block completes */
static inline double window_push(Window *w, double x, long long a, long long L, int is_min, int ring) {
    if (ring) { double held = w->D[w->dp]; w->D[w->dp] = x; w->dp += 1; if (w->dp == a) w->dp = 0; x = held; }
    w->c[w->p] = x;
    if (is_min ? x < w->r : x > w->r) w->r = x;
    w->p += 1;
    if (w->p == L) {
        w->p = 0; w->r = is_min ? INFINITY : -INFINITY; swap_blocks(w);
        suffix(w->q, w->s, L, is_min);
        return w->s[0];
    }
    double v = w->s[w->p];
    if (is_min ? w->r < v : w->r > v) v = w->r;
    return v;
}

/* InlineWindow.push_many then InlineWindow.finish on the window's C state: push xs (count inputs
   pushed before; a future window's first b inputs complete no output), then a future window's last
   min(b, count') outputs, output k the extremum of inputs [k+a, count'-1] (the identity if empty) */
static long long window_finish(Window *w, const double *xs, long long m, long long count, long long a,
                               long long b, long long L, int is_min, int future, int ring, double *out,
                               double *tail) {
    const double ident = is_min ? INFINITY : -INFINITY;
    long long skip = future ? POS(b - count) : 0, k = 0;
    for (long long i = 0; i < m; i++) {
        double v = window_push(w, xs[i], a, L, is_min, ring);
        if (skip) skip--; else out[k++] = v;
    }
    if (!future) return k;
    long long total = count + m, nraw = L + w->p, first = total - nraw;
    memcpy(tail, w->q, (size_t)L * sizeof(double));            /* the previous block, then the current */
    memcpy(tail + L, w->c, (size_t)w->p * sizeof(double));
    suffix(tail, tail, nraw, is_min);
    tail[nraw] = ident;
    long long start = POS(total - b) + a - first, cnt = total < b ? total : b;
    for (long long i = 0; i < cnt; i++) out[k++] = start + i <= nraw ? tail[start + i] : ident;
    return k;
}

/* until_window: push the pairs, then its finish (the previous block's rest, the current block closed) */
static long long until_finish(Until *u, const double *fs, const double *gs, long long m, double *out) {
    long long k = 0;
    for (long long i = 0; i < m; i++) {
        double v;
        until_push(u, fs[i], gs[i], &v);
        if (v == v) out[k++] = v;                                 /* NaN: no block complete yet */
    }
    if (u->have_prev)
        for (long long p = u->pos; p < u->L; p++) {
            double t = u->pf[p];
            if (u->P < t) t = u->P;
            double sp = u->ps[p];
            out[k++] = sp > t ? sp : t;
        }
    double sv = -INFINITY;
    for (long long i = u->n - 1; i >= 0; i--) {
        double fi = u->cf[i], gi = u->cg[i];
        double t = fi < sv ? fi : sv;
        sv = gi > t ? gi : t;
        out[k + i] = sv;
    }
    return k + u->n;
}

/* a number as a double, as the offline monitor reads it (float(v)): floats, ints and numpy's scalars;
   0, or -1 (no error set) for anything else, which the Python program then handles */
static inline int as_double(PyObject *o, double *out) {
    if (PyFloat_Check(o)) { *out = PyFloat_AS_DOUBLE(o); return 0; }
    if (PyLong_Check(o) || strncmp(Py_TYPE(o)->tp_name, "numpy.", 6) == 0) {
        double v = PyFloat_AsDouble(o);
        if (v == -1.0 && PyErr_Occurred()) { PyErr_Clear(); return -1; }
        *out = v;
        return 0;
    }
    return -1;
}

/* a signal's finite value: 0, or -1 (no error set) to hand the sample to Python */
static inline int read_signal(PyObject *vals, PyObject *key, double *out) {
    PyObject *o;
    int r;
    if (PyDict_CheckExact(vals)) {
        o = PyDict_GetItemWithError(vals, key);
        if (o == NULL) { PyErr_Clear(); return -1; }
        r = as_double(o, out);
    } else {
        o = PyObject_GetItem(vals, key);
        if (o == NULL) { PyErr_Clear(); return -1; }
        r = as_double(o, out);
        Py_DECREF(o);
    }
    return (r == 0 && isfinite(*out)) ? 0 : -1;
}

/* fn(*args) -> double (None -> NaN: an operator still warming up, never read) */
static int call_float(PyObject *fn, const double *a, int n, double *out) {
    PyObject *args[8];
    if (n > 8) { PyErr_SetString(PyExc_RuntimeError, "too many arguments"); return -1; }
    for (int i = 0; i < n; i++) {
        args[i] = PyFloat_FromDouble(a[i]);
        if (args[i] == NULL) { for (int k = 0; k < i; k++) Py_DECREF(args[k]); return -1; }
    }
    PyObject *r = PyObject_Vectorcall(fn, args, n, NULL);
    for (int i = 0; i < n; i++) Py_DECREF(args[i]);
    if (r == NULL) return -1;
    if (r == Py_None) { *out = NAN; Py_DECREF(r); return 0; }
    double v = PyFloat_AsDouble(r);
    Py_DECREF(r);
    if (v == -1.0 && PyErr_Occurred()) return -1;
    *out = v;
    return 0;
}

/* ---- the state across: C -> the Python program's cells and lists, and back */
static int list_from(PyObject *list, const double *src, long long n) {
    if (!PyList_Check(list) || PyList_GET_SIZE(list) != n) {
        PyErr_SetString(PyExc_RuntimeError, "stlc native monitor: a state list changed size");
        return -1;
    }
    for (long long i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(src[i]);
        if (f == NULL) return -1;
        PyList_SetItem(list, i, f);   /* steals f, drops the old item */
    }
    return 0;
}
static int list_to(PyObject *list, double *dst, long long n) {
    if (!PyList_Check(list) || PyList_GET_SIZE(list) != n) {
        PyErr_SetString(PyExc_RuntimeError, "stlc native monitor: a state list changed size");
        return -1;
    }
    for (long long i = 0; i < n; i++) {
        double v = PyFloat_AsDouble(PyList_GET_ITEM(list, i));
        if (v == -1.0 && PyErr_Occurred()) return -1;
        dst[i] = v;
    }
    return 0;
}
static PyObject *new_list(const double *src, long long n) {
    PyObject *list = PyList_New(n);
    if (list == NULL) return NULL;
    for (long long i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(src[i]);
        if (f == NULL) { Py_DECREF(list); return NULL; }
        PyList_SET_ITEM(list, i, f);
    }
    return list;
}
static int set_cell(PyObject *cell, PyObject *value) {   /* steals value */
    if (value == NULL) return -1;
    int r = PyCell_Set(cell, value);
    Py_DECREF(value);
    return r;
}
static int get_ll(PyObject *cell, long long *out) {
    PyObject *o = PyCell_GET(cell);
    if (o == NULL) { PyErr_SetString(PyExc_RuntimeError, "empty cell"); return -1; }
    long long v = PyLong_AsLongLong(o);
    if (v == -1 && PyErr_Occurred()) return -1;
    *out = v;
    return 0;
}
static int get_d(PyObject *cell, double *out) {
    PyObject *o = PyCell_GET(cell);
    if (o == NULL) { PyErr_SetString(PyExc_RuntimeError, "empty cell"); return -1; }
    double v = PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) return -1;
    *out = v;
    return 0;
}

static int copy_to_py(Kernel *self) {
    if (!self->dirty) return 0;
    if (set_cell(self->cell[0], PyLong_FromLongLong(self->j)) < 0) return -1;
    if (set_cell(self->cell[1], PyFloat_FromDouble(self->t0)) < 0) return -1;   /* the first stamp is C's too */
    if (PyCell_Set(self->cell[2], self->t_prev ? self->t_prev : Py_None) < 0) return -1;
    if (PyCell_Set(self->cell[3], self->halt ? Py_True : Py_False) < 0) return -1;   /* finish closes in C */
    if (PyCell_Set(self->cell[4], self->closed ? Py_True : Py_False) < 0) return -1;
    for (int i = 0; i < NW; i++) {
        Window *w = &self->win[i];
        long long L = WSIZE[i];
        if (set_cell(w->cell[0], PyLong_FromLongLong(w->p)) < 0) return -1;
        if (set_cell(w->cell[1], PyFloat_FromDouble(w->r)) < 0) return -1;
        if (PyCell_Set(w->cell[2], w->lc) < 0 || PyCell_Set(w->cell[3], w->lq) < 0) return -1;
        if (set_cell(w->cell[4], PyLong_FromLongLong(w->dp)) < 0) return -1;
        if (list_from(w->lc, w->c, L) < 0 || list_from(w->lq, w->q, L) < 0) return -1;
        if (list_from(w->ls, w->s, L + 1) < 0 || list_from(w->lD, w->D, WDELAY[i]) < 0) return -1;
    }
    for (int k = 0; k < ND; k++)
        if (list_from(self->ldl[k], self->dl[k], RSIZE[k]) < 0) return -1;
    for (int i = 0; i < NU; i++) {   /* the op's closure rebinds its lists: fresh ones here too */
        Until *u = &self->until[i];
        if (set_cell(u->cell[0], PyFloat_FromDouble(u->P)) < 0 || set_cell(u->cell[1], PyFloat_FromDouble(u->Fp)) < 0
            || set_cell(u->cell[4], PyLong_FromLongLong(u->pos)) < 0
            || set_cell(u->cell[5], new_list(u->cf, u->n)) < 0 || set_cell(u->cell[6], new_list(u->cg, u->n)) < 0)
            return -1;
        if (u->have_prev) {
            if (set_cell(u->cell[2], new_list(u->ps, u->L)) < 0 || set_cell(u->cell[3], new_list(u->pf, u->L)) < 0)
                return -1;
        } else if (PyCell_Set(u->cell[2], Py_None) < 0 || PyCell_Set(u->cell[3], Py_None) < 0) return -1;
    }
    self->dirty = 0;
    return 0;
}

static int copy_from_py(Kernel *self) {
    if (get_ll(self->cell[0], &self->j) < 0 || get_d(self->cell[1], &self->t0) < 0) return -1;
    PyObject *tp = PyCell_GET(self->cell[2]);
    if (tp == Py_None) tp = NULL;
    Py_XINCREF(tp);
    Py_XSETREF(self->t_prev, tp);
    int h = PyObject_IsTrue(PyCell_GET(self->cell[3]));
    int c = PyObject_IsTrue(PyCell_GET(self->cell[4]));
    if (h < 0 || c < 0) return -1;
    self->halt = h; self->closed = c;
    for (int i = 0; i < NW; i++) {
        Window *w = &self->win[i];
        long long L = WSIZE[i];
        if (get_ll(w->cell[0], &w->p) < 0 || get_d(w->cell[1], &w->r) < 0 || get_ll(w->cell[4], &w->dp) < 0)
            return -1;
        PyObject *lc = PyCell_GET(w->cell[2]), *lq = PyCell_GET(w->cell[3]);
        if (lc == NULL || lq == NULL) { PyErr_SetString(PyExc_RuntimeError, "empty cell"); return -1; }
        Py_INCREF(lc); Py_XSETREF(w->lc, lc);
        Py_INCREF(lq); Py_XSETREF(w->lq, lq);
        w->c = w->A; w->q = w->B;
        if (list_to(lc, w->c, L) < 0 || list_to(lq, w->q, L) < 0) return -1;
        if (list_to(w->ls, w->s, L + 1) < 0 || list_to(w->lD, w->D, WDELAY[i]) < 0) return -1;
    }
    for (int k = 0; k < ND; k++)
        if (list_to(self->ldl[k], self->dl[k], RSIZE[k]) < 0) return -1;
    for (int i = 0; i < NU; i++) {
        Until *u = &self->until[i];
        PyObject *cf = PyCell_GET(u->cell[5]), *cg = PyCell_GET(u->cell[6]), *ps = PyCell_GET(u->cell[2]);
        if (get_d(u->cell[0], &u->P) < 0 || get_d(u->cell[1], &u->Fp) < 0 || get_ll(u->cell[4], &u->pos) < 0)
            return -1;
        if (cf == NULL || cg == NULL || !PyList_Check(cf) || PyList_GET_SIZE(cf) > u->L) {
            PyErr_SetString(PyExc_RuntimeError, "stlc native monitor: an until block changed shape");
            return -1;
        }
        u->n = PyList_GET_SIZE(cf);
        if (list_to(cf, u->cf, u->n) < 0 || list_to(cg, u->cg, u->n) < 0) return -1;
        u->have_prev = ps != NULL && ps != Py_None;
        if (u->have_prev && (list_to(ps, u->ps, u->L) < 0 || list_to(PyCell_GET(u->cell[3]), u->pf, u->L) < 0))
            return -1;
    }
    self->dirty = 0;
    return 0;
}

/* the Python program holds the state from the outermost to_py to its from_py */
static int to_py(Kernel *self) {
    if (self->depth++ > 0) return 0;
    if (!self->bound) {   /* build the Python program now (the monitor's _program calls bind) */
        PyObject *r = self->binder ? PyObject_CallNoArgs(self->binder) : NULL;
        Py_XDECREF(r);
        if (r != NULL && !self->bound)
            PyErr_SetString(PyExc_RuntimeError, "stlc native monitor: the program was not bound");
        if (!self->bound) { self->depth--; return -1; }
    }
    if (copy_to_py(self) < 0) { self->depth--; return -1; }
    return 0;
}
static int from_py(Kernel *self) {
    if (self->depth == 0 || --self->depth > 0) return 0;
    return copy_from_py(self);
}

/* the Python program runs this sample: state across, call, state back (keeping fn's error first) */
static PyObject *python_sample(Kernel *self, int step, PyObject *const *args, size_t nargsf,
                               PyObject *kwnames) {
    if (self->depth > 0) return PyObject_Vectorcall(step ? self->py_step : self->py_update, args, nargsf, kwnames);
    if (to_py(self) < 0) return NULL;   /* binds the program first if it is not built yet */
    PyObject *res = PyObject_Vectorcall(step ? self->py_step : self->py_update, args, nargsf, kwnames);
    PyObject *et, *ev, *tb;
    PyErr_Fetch(&et, &ev, &tb);
    if (from_py(self) < 0) {
        if (et != NULL) { PyErr_Clear(); PyErr_Restore(et, ev, tb); }
        Py_XDECREF(res);
        return NULL;
    }
    PyErr_Restore(et, ev, tb);
    return res;
}

/* one sample's formula work on its signal values `in`; returns 0, -1 (an error set) or 1 (hand the
   sample to Python: a NaN predicate, an extern that raised; nothing has changed then) */
static inline int formula(Kernel *self, const double *in, double *result) {
    const long long j = self->j;
@SAMPLE@
    *result = @TOP@;
    return 0;
slow_clear:
    PyErr_Clear();
slow:
    return 1;
}

/* the same, the values read from the mapping `vals` (1 also for a missing, non-numeric or non-finite one) */
static inline int sample(Kernel *self, PyObject *vals, double *result) {
    double in[NS > 0 ? NS : 1];
    for (int k = 0; k < NS; k++)
        if (read_signal(vals, self->key[k], &in[k]) < 0) return 1;
    return formula(self, in, result);
}

/* the codegen's time check: *tk = t_0 + (j - LAT) dt for a stamp t on the grid (or t = None); the first
   stamp (no t_prev: the Python program's _retime) gives t_0 = t - j dt, into *t0, kept only if the
   sample succeeds (a failed one forgets it, as there). -1: off the grid, not finite, not a float or an
   int (a numpy scalar does its own arithmetic in Python): the Python program decides */
static inline int stamp(Kernel *self, PyObject *t, double *tk, double *t0) {
    *tk = self->t0 + (double)(self->j - LAT) * @DT@;
    if (t == Py_None) {
        if (*tk != *tk) *tk = (double)(self->j - LAT) * @DT@;
        return 0;
    }
    double tv;
    if (as_double(t, &tv) < 0) return -1;
    double g = @GRID@;
    if (-@OFF@ <= g && g <= @OFF@) return 0;
    if (self->t_prev != NULL || !isfinite(tv) || !(PyFloat_CheckExact(t) || PyLong_CheckExact(t))) return -1;
    *t0 = tv - (double)self->j * @DT@;
    *tk = *t0 + (double)(self->j - LAT) * @DT@;
    return 0;
}

/* update_many's per-sample loop: the samples start.. of `times` (a list: stamps or Nones) and `cols`
   (a list per signal) through the fast path, (t_k, value) appended to `out`; returns the index of the
   first sample the fast path does not take (the caller feeds that one to update), or the length */
static PyObject *Kernel_many(Kernel *self, PyObject *args) {
    PyObject *times, *cols, *out;
    Py_ssize_t start;
    if (!PyArg_ParseTuple(args, "O!O!O!n", &PyList_Type, &times, &PyList_Type, &cols, &PyList_Type, &out, &start))
        return NULL;
    Py_ssize_t n = PyList_GET_SIZE(times), i;
    if (PyList_GET_SIZE(cols) != NS) { PyErr_SetString(PyExc_ValueError, "one column per signal"); return NULL; }
    for (int k = 0; k < NS; k++) {
        PyObject *c = PyList_GET_ITEM(cols, k);
        if (!PyList_Check(c) || PyList_GET_SIZE(c) != n) {
            PyErr_SetString(PyExc_ValueError, "columns of the block's length");
            return NULL;
        }
    }
    for (i = start < 0 ? 0 : start; i < n; i++) {
        if (self->halt || self->depth) break;
        PyObject *t = PyList_GET_ITEM(times, i);
        double tk, t0 = self->t0;
        if (stamp(self, t, &tk, &t0) < 0) break;
        double in[NS > 0 ? NS : 1], top;
        int bad = 0;
        for (int k = 0; k < NS; k++)
            if (as_double(PyList_GET_ITEM(PyList_GET_ITEM(cols, k), i), &in[k]) < 0 || !isfinite(in[k])) bad = 1;
        if (bad) break;
        int r = formula(self, in, &top);
        if (r < 0) return NULL;
        if (r > 0) break;
        self->t0 = t0;
        if (t != Py_None) { Py_INCREF(t); Py_XSETREF(self->t_prev, t); }
        self->dirty = 1;
        if (self->j++ >= LAT) {
            PyObject *pair = Py_BuildValue("(dd)", tk, top);
            if (pair == NULL) return NULL;
            PyObject_GC_UnTrack(pair);   /* as in update */
            int e = PyList_Append(out, pair);
            Py_DECREF(pair);
            if (e < 0) return NULL;
        }
    }
    return PyLong_FromSsize_t(i);
}

static PyObject *Kernel_update(Kernel *self, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames) {
    if (nargs != 2 || kwnames != NULL || self->halt || self->depth) goto python;
    PyObject *t = args[0];
    double tk, t0 = self->t0;
    if (stamp(self, t, &tk, &t0) < 0) goto python;
    double top;
    int r = sample(self, args[1], &top);
    if (r < 0) return NULL;
    if (r > 0) goto python;
    self->t0 = t0;
    if (t != Py_None) { Py_INCREF(t); Py_XSETREF(self->t_prev, t); }
    self->dirty = 1;
    if (self->j++ < LAT) return PyList_New(0);
    PyObject *pair = PyTuple_New(2);
    if (pair == NULL) return NULL;
    PyTuple_SET_ITEM(pair, 0, PyFloat_FromDouble(tk));
    PyTuple_SET_ITEM(pair, 1, PyFloat_FromDouble(top));
    /* two floats: never part of a cycle, so out of the collector's sight at once (CPython would untrack
       it at its first collection; a stream that keeps its values otherwise pays ~0.4 us a sample of
       collections walking them) */
    PyObject_GC_UnTrack(pair);
    PyObject *out = PyList_New(1);
    if (out == NULL) { Py_DECREF(pair); return NULL; }
    PyList_SET_ITEM(out, 0, pair);
    return out;
python:
    return python_sample(self, 0, args, (size_t)nargs, kwnames);
}

static PyObject *Kernel_step(Kernel *self, PyObject *const *args, Py_ssize_t nargs, PyObject *kwnames) {
    if (nargs != 1 || kwnames != NULL || self->halt || self->depth) goto python;
    double top;
    int r = sample(self, args[0], &top);
    if (r < 0) return NULL;
    if (r > 0) goto python;
    self->dirty = 1;
    if (self->j++ < LAT) Py_RETURN_NONE;
    return PyFloat_FromDouble(top);
python:
    return python_sample(self, 1, args, (size_t)nargs, kwnames);
}

/* OnlineMonitor.finish: the owed values as (t_k, robustness) pairs, and the monitor closed; None (nothing
   done) where the Python program must do it: a Python operator in the spec, or the state not the C side's */
static PyObject *Kernel_finish(Kernel *self, PyObject *unused) {
    if (NP > 0 || self->halt || self->depth) Py_RETURN_NONE;
    const long long n = self->j;
    double *A = PyMem_Malloc((size_t)(@ARENA@ + 1) * sizeof(double)), *values = NULL;
    long long count = 0;
    if (A == NULL) return PyErr_NoMemory();
    (void)n;
@FINISH@
    if (count < 0) goto bad;
    self->closed = self->halt = 1;
    self->dirty = 1;
    PyObject *list = PyList_New(count);
    if (list == NULL) { PyMem_Free(A); return NULL; }
    const double t0 = self->t0 == self->t0 ? self->t0 : 0.0;
    const long long k0 = POS(n - LAT);
    for (long long i = 0; i < count; i++) {
        PyObject *pair = PyTuple_New(2);
        if (pair == NULL) { Py_DECREF(list); PyMem_Free(A); return NULL; }
        PyTuple_SET_ITEM(pair, 0, PyFloat_FromDouble(t0 + (double)(k0 + i) * @DT@));
        PyTuple_SET_ITEM(pair, 1, PyFloat_FromDouble(values[i]));
        PyObject_GC_UnTrack(pair);   /* as in update */
        PyList_SET_ITEM(list, i, pair);
    }
    PyMem_Free(A);
    return list;
bad:
    PyMem_Free(A);
    PyErr_SetString(PyExc_RuntimeError, "stlc native monitor: finish owed more values than the latency");
    return NULL;
}

static PyObject *Kernel_to_py(Kernel *self, PyObject *unused) {
    if (to_py(self) < 0) return NULL;
    Py_RETURN_NONE;
}
static PyObject *Kernel_from_py(Kernel *self, PyObject *unused) {
    if (from_py(self) < 0) return NULL;
    Py_RETURN_NONE;
}
static PyObject *Kernel_state(Kernel *self, PyObject *unused) {   /* the Python program's state() */
    if (self->depth > 0) return PyObject_CallNoArgs(self->py_state);
    return Py_BuildValue("(LdOO)", self->j, self->t0 == self->t0 ? self->t0 : 0.0,
                         self->t_prev ? self->t_prev : Py_None, self->closed ? Py_True : Py_False);
}

static int take(PyObject **slot, PyObject *o) { Py_XINCREF(o); *slot = o; return 0; }

/* Kernel(keys, externs, binder): the state of a fresh monitor in C (what the Python program's factory
   starts from: windows and past delay rings at the identity, delay lines at 0, untils empty, no stamp),
   without the Python program, which bind() attaches (binder() is called to build it when first needed) */
static int Kernel_init(Kernel *self, PyObject *args, PyObject *kw) {
    PyObject *keys, *exts, *binder;
    if (!PyArg_ParseTuple(args, "O!O!O", &PyTuple_Type, &keys, &PyTuple_Type, &exts, &binder)) return -1;
    if (PyTuple_GET_SIZE(keys) != NS || PyTuple_GET_SIZE(exts) != NE) {
        PyErr_SetString(PyExc_ValueError, "stlc native monitor: the program's shape differs from the module's");
        return -1;
    }
    for (int i = 0; i < NS; i++) take(&self->key[i], PyTuple_GET_ITEM(keys, i));
    for (int k = 0; k < NE; k++) take(&self->ext[k], PyTuple_GET_ITEM(exts, k));
    if (binder != Py_None) take(&self->binder, binder);
    self->j = 0; self->t0 = NAN; self->halt = self->closed = self->dirty = self->depth = self->bound = 0;
    for (int i = 0; i < NW; i++) {
        Window *w = &self->win[i];
        long long L = WSIZE[i], n = 3 * L + 1 + WDELAY[i];
        const double ident = WMIN[i] ? INFINITY : -INFINITY;
        w->A = PyMem_Malloc((size_t)n * sizeof(double));
        if (w->A == NULL) { PyErr_NoMemory(); return -1; }
        for (long long k = 0; k < n; k++) w->A[k] = ident;
        w->B = w->A + L; w->s = w->B + L; w->D = w->s + L + 1;
        w->c = w->A; w->q = w->B;
        w->p = w->dp = 0; w->r = ident;
    }
    for (int k = 0; k < ND; k++) {
        self->dl[k] = PyMem_Calloc((size_t)RSIZE[k], sizeof(double));
        if (self->dl[k] == NULL) { PyErr_NoMemory(); return -1; }
    }
    for (int i = 0; i < NU; i++) {
        Until *u = &self->until[i];
        u->L = USIZE[i];
        u->cf = PyMem_Calloc((size_t)(4 * u->L), sizeof(double));
        if (u->cf == NULL) { PyErr_NoMemory(); return -1; }
        u->cg = u->cf + u->L; u->ps = u->cg + u->L; u->pf = u->ps + u->L;
        u->n = u->pos = 0; u->have_prev = 0; u->P = -INFINITY; u->Fp = INFINITY;
    }
    return 0;
}

/* bind(update, step, state, cells, window cells, suffix lists, delay rings, delay lines, until cells,
   pushes): the Python program the state is copied into (to_py) and from (from_py); the C state is the
   one that counts (copied at the next to_py) */
static PyObject *Kernel_bind(Kernel *self, PyObject *args) {
    PyObject *upd, *stp, *sta, *cells, *wcells, *sufs, *rings, *dls, *ucells, *pushes;
    if (self->bound) { PyErr_SetString(PyExc_RuntimeError, "stlc native monitor: bound twice"); return NULL; }
    if (!PyArg_ParseTuple(args, "OOOO!O!O!O!O!O!O!", &upd, &stp, &sta, &PyTuple_Type, &cells, &PyTuple_Type,
                          &wcells, &PyTuple_Type, &sufs, &PyTuple_Type, &rings, &PyTuple_Type, &dls, &PyTuple_Type,
                          &ucells, &PyTuple_Type, &pushes))
        return NULL;
    if (PyTuple_GET_SIZE(cells) != 5 || PyTuple_GET_SIZE(wcells) != NW || PyTuple_GET_SIZE(dls) != ND
        || PyTuple_GET_SIZE(ucells) != NU || PyTuple_GET_SIZE(pushes) != NP) {
        PyErr_SetString(PyExc_ValueError, "stlc native monitor: the program's shape differs from the module's");
        return NULL;
    }
    take(&self->py_update, upd); take(&self->py_step, stp); take(&self->py_state, sta);
    for (int i = 0; i < 5; i++) take(&self->cell[i], PyTuple_GET_ITEM(cells, i));
    for (int i = 0; i < NW; i++) {
        Window *w = &self->win[i];
        PyObject *wc = PyTuple_GET_ITEM(wcells, i);
        for (int k = 0; k < 5; k++) take(&w->cell[k], PyTuple_GET_ITEM(wc, k));
        /* the program's cur/prev lists stand for C's c/q blocks, whichever buffer those are now */
        take(&w->lc, PyCell_GET(w->cell[2]));
        take(&w->lq, PyCell_GET(w->cell[3]));
        take(&w->ls, PyTuple_GET_ITEM(sufs, i));
        take(&w->lD, PyTuple_GET_ITEM(rings, i));
    }
    for (int k = 0; k < ND; k++) take(&self->ldl[k], PyTuple_GET_ITEM(dls, k));
    for (int i = 0; i < NU; i++) {
        PyObject *uc = PyTuple_GET_ITEM(ucells, i);
        for (int k = 0; k < 7; k++) take(&self->until[i].cell[k], PyTuple_GET_ITEM(uc, k));
    }
    for (int k = 0; k < NP; k++) take(&self->push[k], PyTuple_GET_ITEM(pushes, k));
    self->bound = 1;
    self->dirty = 1;
    Py_RETURN_NONE;
}

/* the kernel holds the Python program's closures, whose globals hold the monitor, which holds the
   kernel: a cycle, so the type takes part in the garbage collector (else every monitor leaks) */
#define KERNEL_OBJECTS(DO) \
    DO(self->binder); DO(self->py_update); DO(self->py_step); DO(self->py_state); DO(self->t_prev); \
    for (int i = 0; i < NS; i++) DO(self->key[i]); \
    for (int i = 0; i < 5; i++) DO(self->cell[i]); \
    for (int i = 0; i < NW; i++) { \
        Window *w = &self->win[i]; \
        for (int k = 0; k < 5; k++) DO(w->cell[k]); \
        DO(w->lc); DO(w->lq); DO(w->ls); DO(w->lD); \
    } \
    for (int k = 0; k < ND; k++) DO(self->ldl[k]); \
    for (int i = 0; i < NU; i++) for (int k = 0; k < 7; k++) DO(self->until[i].cell[k]); \
    for (int k = 0; k < NP; k++) DO(self->push[k]); \
    for (int k = 0; k < NE; k++) DO(self->ext[k]);

static int Kernel_traverse(Kernel *self, visitproc visit, void *arg) {
    KERNEL_OBJECTS(Py_VISIT)
    return 0;
}

static int Kernel_clear(Kernel *self) {
    KERNEL_OBJECTS(Py_CLEAR)
    return 0;
}

static void Kernel_dealloc(Kernel *self) {
    PyObject_GC_UnTrack(self);
    Kernel_clear(self);
    for (int i = 0; i < NW; i++) { PyMem_Free(self->win[i].A); self->win[i].A = NULL; }
    for (int k = 0; k < ND; k++) { PyMem_Free(self->dl[k]); self->dl[k] = NULL; }
    for (int i = 0; i < NU; i++) { PyMem_Free(self->until[i].cf); self->until[i].cf = NULL; }
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Kernel_methods[] = {
    {"update", (PyCFunction)(void (*)(void))Kernel_update, METH_FASTCALL | METH_KEYWORDS,
     "update(t, values) -> [(t_k, robustness)]: OnlineMonitor.update, natively"},
    {"step", (PyCFunction)(void (*)(void))Kernel_step, METH_FASTCALL | METH_KEYWORDS,
     "step(values) -> robustness | None: OnlineMonitor.step, natively"},
    {"many", (PyCFunction)Kernel_many, METH_VARARGS,
     "many(times, columns, out, start) -> index: update_many's loop, natively, up to the first hand-over"},
    {"finish", (PyCFunction)Kernel_finish, METH_NOARGS,
     "finish() -> [(t_k, robustness)] | None: OnlineMonitor.finish, natively (None: not in C)"},
    {"bind", (PyCFunction)Kernel_bind, METH_VARARGS, "attach the Python program (see Kernel_bind)"},
    {"to_py", (PyCFunction)Kernel_to_py, METH_NOARGS, "write the state into the Python program"},
    {"from_py", (PyCFunction)Kernel_from_py, METH_NOARGS, "take the state from the Python program"},
    {"state", (PyCFunction)Kernel_state, METH_NOARGS, "(samples, t0, t_prev, closed)"},
    {NULL, NULL, 0, NULL}
};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "@MODNAME@.Kernel",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_traverse = (traverseproc)Kernel_traverse,
    .tp_clear = (inquiry)Kernel_clear,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_methods = Kernel_methods,
};

static struct PyModuleDef moddef = {PyModuleDef_HEAD_INIT, "@MODNAME@", NULL, -1, NULL};

PyMODINIT_FUNC PyInit_@MODNAME@(void) {
    if (PyType_Ready(&KernelType) < 0) return NULL;
    PyObject *m = PyModule_Create(&moddef);
    if (m == NULL) return NULL;
    Py_INCREF(&KernelType);
    if (PyModule_AddObject(m, "Kernel", (PyObject *)&KernelType) < 0) { Py_DECREF(&KernelType); Py_DECREF(m); return NULL; }
    return m;
}
"""
