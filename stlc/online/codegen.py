"""The online monitor's per-sample program: straight-line Python source over a :class:`Compiler`'s nodes.

One closure factory per monitor. Its locals are the state the hot path touches -- the sample count
``j``, each inline window's block position, running extremum and block lists, each delay line's ring
-- so the per-sample code reads them as closure cells (``LOAD_DEREF``), never a global or attribute
lookup, and allocates nothing but the returned value. Delay lines are preallocated rings indexed by
``j mod d`` (the slot written ``d`` samples ago is the one read), shared by every consumer of the
same child and delay.

The fixed work of one ``update(t, vals)``: one flag test (``halt``: finished, or lists a numpy block
left lazy), the output stamp ``t_0 + (j - latency) dt`` and the grid check against it as one chained comparison
(``t_0`` is NaN until a stamp was seen, so the first stamp also takes the cold path, ``_retime``),
a dict read and a finiteness test per signal, and the returned ``[(t_k, value)]``. Measured with
``sys.settrace`` opcode counts: f1 of bench/online.py 72 -> 66 bytecodes per update, f2 172 -> 166.
"""

from __future__ import annotations

from functools import lru_cache

from .windows import InlineWindow


@lru_cache(maxsize=512)
def code_object(source: str, filename: str):
    """``compile(source, filename, "exec")``, kept: compiling the generated program is most of a
    monitor's construction (~4 ms of ~8 for f2 of bench/online.py), and monitors of one spec (one per
    episode, per run) have the same source. Code objects are immutable, so sharing them is safe."""
    return compile(source, filename, "exec")


class Program:
    """Source of ``_factory()`` for one compiled formula (see :meth:`source`)."""

    def __init__(self, comp, dt: float, off_grid: float, record: tuple[str, ...] = ()):
        self.comp = comp
        self.dt, self.off = repr(float(dt)), repr(float(off_grid))   # literals: no global lookups
        self.record = record          # vars appended, as one tuple per sample, to ``_rec`` (intervals)
        self.windows = [n for n in comp.order if isinstance(n.op, InlineWindow)]

    def state_names(self) -> list[str]:
        names = ["j"]
        for n in self.windows:
            names += n.op.state_names(f"_w{n.index}")
        return names

    # ---- one sample
    def body(self, warm: bool) -> list[str]:
        """Lines computing every sub-formula of this sample from the signal locals ``s0, s1, ...``;
        ``warm`` adds the guards of the first samples (``j`` is the sample's index)."""
        comp = self.comp
        lines = list(comp.term_lines)
        checked = [p for p in comp.predicates if p not in comp.nan_free]
        if checked:
            lines.append(f"_c = {' + '.join(checked)}")
            values = "".join(comp.signal_vars[x] + ", " for x in comp.signals)
            lines.append(f"if _c != _c: _nan_found(j, ({values}))")
        moduli = sorted({d for (_, d) in comp.delay_names})
        lines += [f"_m{d} = j % {d}" for d in moduli]
        emitted: set = set()

        def aligned(child, target_latency: int, out: list) -> str:
            d = target_latency - child.latency
            if d == 0:
                return child.var
            key = (child.index, d)
            ring = comp.delay_names[key]
            var = f"{child.var}_d{d}"
            if key not in emitted:
                emitted.add(key)
                step = [f"{var} = {ring}[_m{d}]", f"{ring}[_m{d}] = {child.var}"]
                if warm and child.latency:
                    out.append(f"if j >= {child.latency}:")
                    out += ["    " + s for s in step]
                else:
                    out += step
            return var

        for n in comp.order:
            if n.kind in ("pred", "const"):
                continue
            body: list[str] = []
            pre: list[str] = []
            args = [aligned(c, n.in_latency, pre) for c in n.children]
            if n.kind == "not":
                body.append(f"{n.var} = -{args[0]}")
            elif n.kind == "and":
                body += comp.sem.fold(n.var, args, "min")
            elif n.kind == "or":
                body += comp.sem.fold(n.var, args, "max")
            elif n.kind == "iff":
                body += comp.sem.iff_code(n.var, args[0], args[1])
            elif isinstance(n.op, InlineWindow):
                arg = args[0]
                if not arg.isidentifier():
                    body.append(f"_x{n.index} = {arg}")
                    arg = f"_x{n.index}"
                body += n.op.lines(f"_w{n.index}", arg, n.var)
            else:
                body.append(f"{n.var} = _push{n.index}({', '.join(args)})")
            lines += pre
            if warm and n.in_latency > 0:
                lines.append(f"if j >= {n.in_latency}:")
                lines += ["    " + b for b in body]
            else:
                lines += body
        if self.record:
            lines.append(f"_rec(({''.join(v + ', ' for v in self.record)}))")
        return lines

    def many(self, steady, warm, block) -> list[str]:
        """``many(times, columns, out)``: :meth:`update`'s body in one loop over a block (``times`` an
        iterable of stamps or ``None``s, ``columns`` one list per signal), appending ``(t, value)``; the
        same checks, errors and state, without a call per sample."""
        comp = self.comp
        sv = [comp.signal_vars[s] for s in comp.signals]
        lat, top = comp.top.latency, comp.top.var
        row = "{" + ", ".join(f"{s!r}: {v}" for s, v in zip(comp.signals, sv)) + "}"
        if len(sv) == 1:
            check = [f"if {sv[0]} - {sv[0]} != 0.0: _bad_input({row}, j)"]
        elif sv:
            check = [f"_c = {' + '.join(sv)}", f"if _c - _c != 0.0: _bad_input({row}, j)"]
        else:
            check = []
        if lat:
            compute = [f"if j >= {lat}:", *block(steady, 1), f"    append((_tk, {top}))",
                       "else:", *block(warm, 1)]
        else:
            compute = [*steady, f"append((_tk, {top}))"]
        return ["    def many(times, columns, out):",
                f"        {'nonlocal ' + ', '.join(self.state_names())}, t0, t_prev",
                "        if halt: _halt()",
                "        append = out.append",
                f"        for t, {''.join(v + ', ' for v in sv)} in zip(times, *columns):",
                "            prev = t_prev",
                *["            " + ln for ln in self.time_check()],
                "            try:",
                *["                " + ln for ln in [*check, *compute, "pass"]],
                "            except TypeError:",
                *["                " + ln for ln in self.untime()],
                f"                _bad_input({row}, j)",
                "                raise",
                "            except BaseException:",
                *["                " + ln for ln in self.untime()],
                "                raise",
                "            j += 1"]

    def time_check(self) -> list[str]:
        """``_tk = t_0 + (j - latency) dt``, the stamp of the value sample ``j`` makes final, and sample
        ``j``'s own stamp ``t`` against the grid, ``|t - (_tk + latency dt)| <= tol``, one chained
        comparison (the grid point by way of ``_tk``: the same up to rounding, and one float operation
        less). ``t_0`` is NaN until a stamp is seen, so the first stamp fails the comparison too and
        ``_retime`` (off the fast path) sets ``t_0`` from it or raises E602; without stamps ``t_0 = 0``."""
        lat = self.comp.top.latency
        grid = f"t - _tk - {lat * float(self.dt)!r}" if lat else "t - _tk"
        k = f"(j - {lat})" if lat else "j"
        return [f"_tk = t0 + {k} * {self.dt}",
                "if t is not None:",
                f"    if not -{self.off} <= {grid} <= {self.off}: _tk = _retime(t)",
                "    t_prev = t",
                f"elif _tk != _tk: _tk = {k} * {self.dt}"]

    @staticmethod
    def untime() -> list[str]:
        """A failed sample consumes nothing: its stamp is forgotten, and ``t_0`` if it was the first."""
        return ["t_prev = prev", "if prev is None: t0 = NAN"]

    # ---- the closures
    def source(self) -> str:
        """Source of ``_factory()``, which returns the monitor's closures sharing one state:
        ``update(t, vals)``, ``step(vals)``, ``run(columns, out)`` (many samples: a whole trace or an
        ``update_many`` block), ``state()``, ``close()``, ``sync()`` (the windows' scalars back into
        their op objects, for ``finish`` and blocks), ``load(count, lazy)`` (the reverse, and the sample
        count, after a block computed by :mod:`stlc.online.blocks`; ``lazy``: the windows' lists are
        not written yet, and the first per-sample call writes them, ``_materialise()``)."""
        comp = self.comp
        sv = [comp.signal_vars[s] for s in comp.signals]
        loads = [f"{v} = vals[{s!r}]" for s, v in zip(comp.signals, sv)]
        # finite inputs only (E411/E412): x - x is 0.0 for a finite x, NaN for NaN and +-inf
        if len(sv) == 1:
            loads.append(f"if {sv[0]} - {sv[0]} != 0.0: _bad_input(vals, j)")
        elif sv:
            loads += [f"_c = {' + '.join(sv)}", "if _c - _c != 0.0: _bad_input(vals, j)"]
        top, lat = comp.top.var, comp.top.latency
        steady, warm = self.body(False), self.body(True)
        nonlocal_line = "nonlocal " + ", ".join(self.state_names())

        def block(lines, depth):
            return ["    " * depth + ln for ln in [*lines, "pass"]]

        def guarded(depth, warm_return):
            if lat == 0:
                return block(steady, depth)
            ind = "    " * depth
            return [f"{ind}if j >= {lat}:", *block(steady, depth + 1), f"{ind}else:", *block(warm, depth + 1),
                    f"{ind}    j += 1", f"{ind}    return {warm_return}"]

        # halt = closed or stale: one test on the fast path for both (E605, lists a block left lazy)
        init = ["    j = 0", "    t0 = NAN", "    t_prev = None", "    closed = False",
                "    stale = False", "    halt = False"]
        for n in self.windows:
            init += ["    " + ln for ln in n.op.init_lines(f"_w{n.index}", f"_W{n.index}")]
        sync = []
        for n in self.windows:
            sync += ["        " + ln for ln in n.op.sync_lines(f"_w{n.index}", f"_W{n.index}")]
        load = []
        for n in self.windows:
            load += ["        " + ln for ln in n.op.load_lines(f"_w{n.index}", f"_W{n.index}")]
        out = ["def _factory():", *init,
               "    def update(t, vals):",
               f"        {nonlocal_line}, t0, t_prev",
               "        if halt: _halt()",
               "        prev = t_prev",
               *["        " + ln for ln in self.time_check()],
               "        try:",
               *block(loads, 3),
               *guarded(3, "[]"),
               "        except KeyError as exc:",
               *["            " + ln for ln in self.untime()],
               "            _missing_signal(exc, vals, j)",
               "        except TypeError:",
               *["            " + ln for ln in self.untime()],
               "            _bad_input(vals, j)",
               "            raise",
               "        except BaseException:",
               *["            " + ln for ln in self.untime()],
               "            raise",
               "        j += 1",
               f"        return [(_tk, {top})]",
               "    def step(vals):",
               f"        {nonlocal_line}",
               "        if halt: _halt()",
               "        try:",
               *block(loads, 3),
               *guarded(3, "None"),
               "        except KeyError as exc:",
               "            _missing_signal(exc, vals, j)",
               "        except TypeError:",
               "            _bad_input(vals, j)",
               "            raise",
               "        j += 1",
               f"        return {top}",
               "    def run(columns, out):",
               f"        {nonlocal_line}",
               "        if stale: _materialise()",
               "        append = out.append",
               f"        for {', '.join(sv) + ',' if sv else '_'} in {'zip(*columns)' if sv else 'columns[0]'}:",
               f"            if j >= {lat}:",
               *block(steady, 4),
               f"                append({top})",
               "            else:",
               *block(warm, 4),
               "            j += 1",
               *self.many(steady, warm, block),
               "    def state():",
               "        return j, (t0 if t0 == t0 else 0.0), t_prev, closed",
               "    def set_time(first, last):",
               "        nonlocal t0, t_prev",
               "        if first is not None:",
               "            t0 = first",
               "        t_prev = last",
               "    def _retime(t):",
               "        nonlocal t0",
               "        if t_prev is None and t - t == 0.0:",
               f"            t0 = t - j * {self.dt}",
               f"            return t0 + {'(j - ' + str(lat) + ')' if lat else 'j'} * {self.dt}",
               "        else:",
               "            _time_error(t, t_prev, j)",
               "    def _halt():",
               "        if closed: _closed()",
               "        _materialise()",
               "    def close():",
               "        nonlocal closed, halt",
               "        closed = halt = True",
               "    def sync():",
               *sync, "        pass",
               "    def load(count, lazy):",
               f"        {nonlocal_line}, stale, halt",
               "        j = count",
               "        stale = lazy",
               "        halt = closed or lazy",
               *load,
               "    return update, step, run, many, state, set_time, close, sync, load",
               ""]
        return "\n".join(out)
