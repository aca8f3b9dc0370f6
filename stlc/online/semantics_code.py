"""How one semantics is written as the online monitor's Python source and window operators."""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from ..diagnostics import Diagnostic, SpecError
from ..semantics import Semantics, logaddexp
from .terms import max2, min2
from .windows import future_extremum, lse_window, past_extremum

INF = math.inf


class SemanticsCode:
    """How one semantics is written as Python source (connectives) and as window operators."""

    exact = True

    def __init__(self, semantics: Semantics, realtime: bool = False):
        self.semantics = semantics
        self.realtime = realtime
        self.helpers: dict[str, Any] = {}
        try:
            self.conj2, self.disj2, self.iff2 = semantics.scalar_rules()
        except TypeError:
            raise SpecError([Diagnostic("E603", f"the online monitor supports the standard and logsumexp "
                                                f"semantics, not {semantics}",
                                        help="check the trace offline, or use Standard()/LogSumExp(k)")]) from None
        self.exact = semantics.exact
        if not self.exact:
            self.helpers = {"_conj2": self.conj2, "_disj2": self.disj2, "_iff2": self.iff2}
            self.k = float(semantics.k)   # the sliding log-sum-exp windows work on k x

    # ---- source for the connectives (target, args) -> lines
    def fold(self, target: str, args: Sequence[str], kind: str) -> list[str]:
        if self.exact:
            cmp = "<" if kind == "min" else ">"
            lines = [f"{target} = {args[0]}"]
            lines += [f"if {a} {cmp} {target}: {target} = {a}" for a in args[1:]]
            return lines
        fn = "_conj2" if kind == "min" else "_disj2"
        expr = args[0]
        for a in args[1:]:
            expr = f"{fn}({expr}, {a})"
        return [f"{target} = {expr}"]

    def iff_code(self, target: str, x: str, y: str) -> list[str]:
        if self.exact:
            return [f"{target} = 0.0 if {x} == {y} else -abs({x} - {y})"]
        return [f"{target} = _iff2({x}, {y})"]

    # ---- python combine functions for finish() (same arithmetic as the generated source)
    def combine(self, kind: str) -> Callable[[Sequence[float]], float]:
        op = self.conj2 if kind == "min" else self.disj2

        def fold(xs):
            out = xs[0]
            for x in xs[1:]:
                out = op(out, x)
            return out
        return fold

    def iff(self, x, y):
        if self.exact:
            return 0.0 if x == y else -abs(x - y)
        return self.iff2(x, y)

    # ---- temporal operators
    def future_window(self, a, b, is_min):
        if self.realtime:
            return self._realtime_window(a, b, is_min, True)
        if self.exact:
            return future_extremum(a, b, is_min)
        return lse_window(a, b, is_min, self.k, True)

    def past_window(self, a, b, is_min):
        if self.realtime and b is not None:
            return self._realtime_window(a, b, is_min, False)
        if self.exact:
            return past_extremum(a, b, is_min)
        return lse_window(a, b, is_min, self.k, False)

    def _realtime_window(self, a, b, is_min, future):
        from . import realtime as rt

        make = rt.future_window if future else rt.past_window
        if self.exact:
            return make(a, b, min2 if is_min else max2, INF if is_min else -INF)
        kk = self.k
        scale = -kk if is_min else kk
        inv = -1.0 / kk if is_min else 1.0 / kk
        return make(a, b, logaddexp, -INF, lambda x: x * scale, lambda v: v * inv)
