"""The hand-computed conformance table: one row per operator (and per corner of it).

Every expected robustness signal below was computed by hand from the definitions of issue 2 /
stlc/semantics.py (the arithmetic is in the comment next to each row), not by running any monitor.
It is meant to be run against every backend::

    from conformance import CONFORMANCE, conformance_params, check_row

    @pytest.mark.parametrize("row", conformance_params())
    def test_my_backend(row):
        check_row(row, lambda doc, name, signals, dt: my_backend_robustness(doc, name, signals, dt))

A row is ``Row(name, spec_text, signals, dt, expected, check_horizon)``; ``spec_text`` is a complete
``.stl`` source whose spec ``phi`` is the one to evaluate; ``expected`` has one value per sample
(``inf``/``-inf`` where a window is empty). Rows with ``check_horizon=False`` have traces shorter
than the spec's horizon on purpose (they test clipping); evaluate them with clipped windows
(``Document.robustness(..., check_horizon=False)``). ``tests/conftest.py`` puts this folder on
``sys.path`` so ``import conformance`` works from any test folder.

Shared traces (dt = 1 unless a row says otherwise), samples k = 0 .. 4::

    x = [1, -2, 3, 0.5, -1]        y = [2, 0, -1, 4, 1]
    a = [2, 1, 3, -1, 5]           b = [-1, -3, 4, -2, 6]
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Optional, Sequence

INF = math.inf
X = [1.0, -2.0, 3.0, 0.5, -1.0]
Y = [2.0, 0.0, -1.0, 4.0, 1.0]
A = [2.0, 1.0, 3.0, -1.0, 5.0]
B = [-1.0, -3.0, 4.0, -2.0, 6.0]
XY = {"x": X, "y": Y}
AB = {"a": A, "b": B}


class Row(NamedTuple):
    name: str
    spec_text: str
    signals: dict
    dt: float
    expected: list
    check_horizon: bool = True
    spec: str = "phi"


def _src(formula: str, signals: Sequence[str] = ("x", "y"), header: str = "") -> str:
    return f"signal {', '.join(signals)}\n{header}spec phi = {formula}\n"


def _row(name, formula, expected, signals=XY, dt=1.0, header="", check_horizon=True):
    return Row(name, _src(formula, tuple(signals), header), dict(signals), dt, list(expected), check_horizon)


CONFORMANCE: list[Row] = [
    # ---------------------------------------------------------------- predicates: a >= b and a > b are a - b,
    # a <= b and a < b are b - a
    _row("gt_zero", "x > 0", [1, -2, 3, 0.5, -1]),                      # x - 0
    _row("ge_one", "x >= 1", [0, -3, 2, -0.5, -2]),                     # x - 1
    _row("lt_one", "x < 1", [0, 3, -2, 0.5, 2]),                        # 1 - x
    _row("le_signal", "x <= y", [1, 2, -4, 3.5, 2]),                    # y - x
    _row("const_gt_signal", "2 > x", [1, 4, -1, 1.5, 3]),               # 2 - x
    # ---------------------------------------------------------------- arithmetic
    _row("add", "x + y >= 0", [3, -2, 2, 4.5, 0]),                      # 1+2, -2+0, 3-1, .5+4, -1+1
    _row("sub", "x - y >= 0", [-1, -2, 4, -3.5, -2]),                   # 1-2, -2-0, 3+1, .5-4, -1-1
    _row("mul", "x * y >= 1", [1, -1, -4, 1, -2]),                      # x*y = [2, 0, -3, 2, -1], minus 1
    _row("div", "x / 2 >= 0", [0.5, -1, 1.5, 0.25, -0.5]),
    _row("div_left_assoc", "x / 2 / 2 >= 0", [0.25, -0.5, 0.75, 0.125, -0.25]),   # (x/2)/2
    _row("sub_left_assoc", "x - y - 1 >= 0", [-2, -3, 3, -4.5, -3]),    # (x-y)-1
    _row("pow_square", "x ^ 2 >= 1", [0, 3, 8, -0.75, 0]),              # x^2 = [1, 4, 9, .25, 1], minus 1
    _row("pow_cube", "x ^ 3 >= 0", [1, -8, 27, 0.125, -1]),
    _row("pow_negative", "x ^ -1 >= 0", [1, -0.5, 1 / 3, 2, -1]),       # 1/x
    _row("pow_const", "x >= 2 ^ 3 - 10", [3, 0, 5, 2.5, 1]),            # x - (8 - 10) = x + 2
    _row("neg_binds_looser_than_pow", "-x ^ 2 >= -1", [0, -3, -8, 0.75, 0]),   # -(x^2) + 1
    _row("mul_binds_tighter_than_add", "x + y * 2 >= 0", [5, -2, 1, 8.5, 1]),  # y*2 = [4, 0, -2, 8, 2], + x
    _row("abs", "abs(x) >= 1", [0, 1, 2, -0.5, 0]),                     # |x| = [1, 2, 3, .5, 1], minus 1
    _row("min2", "min(x, y) >= 0", [1, -2, -1, 0.5, -1]),
    _row("max3", "max(x, y, 0) >= 1", [1, -1, 2, 3, 0]),                # max = [2, 0, 3, 4, 1], minus 1
    _row("sqrt", "sqrt(abs(x)) >= 1",                                   # sqrt([1, 2, 3, .5, 1]) - 1
         [0, math.sqrt(2) - 1, math.sqrt(3) - 1, math.sqrt(0.5) - 1, 0]),
    _row("unary_minus", "-x >= 0", [-1, 2, -3, -0.5, 1]),
    _row("unary_minus_paren", "-(x - y) >= 0", [1, 2, -4, 3.5, 2]),     # y - x
    # ---------------------------------------------------------------- boolean
    _row("true", "true", [INF] * 5),
    _row("false", "false", [-INF] * 5),
    _row("not", "not (x > 0)", [-1, 2, -3, -0.5, 1]),
    _row("not_not", "not not (x > 0)", [1, -2, 3, 0.5, -1]),
    _row("and", "x > 0 and y > 0", [1, -2, -1, 0.5, -1]),               # min(x, y)
    _row("or", "x > 0 or y > 0", [2, 0, 3, 4, 1]),                      # max(x, y)
    _row("and_true", "x > 0 and true", [1, -2, 3, 0.5, -1]),            # min(x, inf) = x
    _row("and_false", "x > 0 and false", [-INF] * 5),
    _row("or_false", "x > 0 or false", [1, -2, 3, 0.5, -1]),
    # implies: max(-x, y) = max([-1, 2, -3, -.5, 1], [2, 0, -1, 4, 1])
    _row("implies", "x > 0 implies y > 0", [2, 2, -1, 4, 1]),
    # right-associative: x>0 implies (y>0 implies x>1) = max(-x, -y, x-1)
    # -x = [-1, 2, -3, -.5, 1], -y = [-2, 0, 1, -4, -1], x-1 = [0, -3, 2, -.5, -2]
    _row("implies_right_assoc", "x > 0 implies y > 0 implies x > 1", [0, 2, 2, -0.5, 1]),
    # iff: -|x - y| = -|[-1, -2, 4, -3.5, -2]|
    _row("iff", "x > 0 iff y > 0", [-1, -2, -4, -3.5, -2]),
    _row("iff_same_infinity", "true iff true", [0] * 5, signals={"x": X}),     # -|inf - inf| := 0
    _row("iff_opposite_infinities", "true iff false", [-INF] * 5, signals={"x": X}),
    _row("iff_finite_infinite", "x > 0 iff true", [-INF] * 5, signals={"x": X}),
    # and binds tighter than or: x>0 or (y>0 and x>1) = max(x, min(y, x-1))
    # min(y, x-1) = min([2, 0, -1, 4, 1], [0, -3, 2, -.5, -2]) = [0, -3, -1, -.5, -2]; max with x
    _row("and_tighter_than_or", "x > 0 or y > 0 and x > 1", [1, -2, 3, 0.5, -1]),
    # (x>0 or y>0) and x>1 = min([2, 0, 3, 4, 1], [0, -3, 2, -.5, -2])
    _row("parenthesised_or", "(x > 0 or y > 0) and x > 1", [0, -3, 2, -0.5, -2]),
    # not binds tighter than and: min(-x, y) = min([-1, 2, -3, -.5, 1], [2, 0, -1, 4, 1])
    _row("not_tighter_than_and", "not x > 0 and y > 0", [-1, 0, -3, -0.5, 1]),
    # ---------------------------------------------------------------- future, bounded (x = [1, -2, 3, .5, -1])
    # k0 min(1,-2,3) k1 min(-2,3,.5) k2 min(3,.5,-1) k3 min(.5,-1) (clipped) k4 min(-1)
    _row("always_0_2", "always[0, 2] (x > 0)", [-2, -2, -1, -1, -1]),
    _row("G_alias", "G[0, 2] (x > 0)", [-2, -2, -1, -1, -1]),
    # k0 max(1,-2,3) k1 max(-2,3,.5) k2 max(3,.5,-1) k3 max(.5,-1) k4 -1
    _row("eventually_0_2", "eventually[0, 2] (x > 0)", [3, 3, 3, 0.5, -1]),
    _row("F_alias", "F[0, 2] (x > 0)", [3, 3, 3, 0.5, -1]),
    # [k+1, k+2]: k0 min(-2,3) k1 min(3,.5) k2 min(.5,-1) k3 min(-1) k4 empty -> +inf
    _row("always_1_2", "always[1, 2] (x > 0)", [-2, 0.5, -1, -1, INF]),
    # k0 max(-2,3) k1 max(3,.5) k2 max(.5,-1) k3 -1 k4 empty -> -inf
    _row("eventually_1_2", "eventually[1, 2] (x > 0)", [3, 3, 0.5, -1, -INF]),
    _row("always_point_0", "always[0, 0] (x > 0)", [1, -2, 3, 0.5, -1]),
    _row("always_point_1", "always[1, 1] (x > 0)", [-2, 3, 0.5, -1, INF]),          # x[k+1], empty at k4
    _row("eventually_point_1", "eventually[1, 1] (x > 0)", [-2, 3, 0.5, -1, -INF]),
    # dt = 0.5 s: [0, 1] s = [0, 2] samples, [0.5, 1] s = [1, 2] samples
    _row("always_seconds_dt_half", "always[0, 1] (x > 0)", [-2, -2, -1, -1, -1], dt=0.5),
    _row("eventually_seconds_dt_half", "eventually[0.5, 1] (x > 0)", [3, 3, 0.5, -1, -INF], dt=0.5),
    # dt = 0.1: 0.3 s is 3 samples even though 0.3 / 0.1 = 2.9999999999999996
    _row("bound_float_rounding", "always[0.3, 0.3] (x > 0)", [0.5, -1, INF, INF, INF], dt=0.1),
    # window longer than the trace: every window clipped to [k, 4] (trace shorter than the horizon)
    _row("always_window_longer_than_trace", "always[0, 10] (x > 0)", [-2, -2, -1, -1, -1], check_horizon=False),
    # ev[0,1] x = [max(1,-2), max(-2,3), max(3,.5), max(.5,-1), -1] = [1, 3, 3, .5, -1]
    # al[0,1] of it = [min(1,3), min(3,3), min(3,.5), min(.5,-1), -1]
    _row("nested_always_eventually", "always[0, 1] eventually[0, 1] (x > 0)", [1, 3, 0.5, -1, -1]),
    # ---------------------------------------------------------------- future, unbounded
    _row("always_unbounded", "always (x > 0)", [-2, -2, -1, -1, -1]),                # suffix min
    _row("eventually_unbounded", "eventually (x > 0)", [3, 3, 3, 0.5, -1]),          # suffix max
    _row("always_0_inf", "always[0, inf] (x > 0)", [-2, -2, -1, -1, -1]),
    # [k+2, 4]: k0 min(3,.5,-1) k1 min(.5,-1) k2 min(-1) k3, k4 empty
    _row("always_2_inf", "always[2, inf] (x > 0)", [-1, -1, -1, INF, INF]),
    # [k+3, 4]: k0 max(.5,-1) k1 max(-1) then empty
    _row("eventually_3_inf", "eventually[3, inf] (x > 0)", [0.5, -1, -INF, -INF, -INF]),
    # ---------------------------------------------------------------- past, bounded
    # [k-2, k] clipped at 0: k0 {1} k1 {1,-2} k2 {1,-2,3} k3 {-2,3,.5} k4 {3,.5,-1}
    _row("historically_0_2", "historically[0, 2] (x > 0)", [1, -2, -2, -2, -1]),
    _row("H_alias", "H[0, 2] (x > 0)", [1, -2, -2, -2, -1]),
    _row("once_0_2", "once[0, 2] (x > 0)", [1, 1, 3, 3, 3]),
    _row("O_alias", "O[0, 2] (x > 0)", [1, 1, 3, 3, 3]),
    # [k-2, k-1]: k0 empty k1 {1} k2 {1,-2} k3 {-2,3} k4 {3,.5}
    _row("historically_1_2", "historically[1, 2] (x > 0)", [INF, 1, -2, -2, 0.5]),
    _row("once_1_2", "once[1, 2] (x > 0)", [-INF, 1, 1, 3, 3]),
    # ---------------------------------------------------------------- past, unbounded
    _row("historically_unbounded", "historically (x > 0)", [1, -2, -2, -2, -2]),     # prefix min
    _row("once_unbounded", "once (x > 0)", [1, 1, 3, 3, 3]),                         # prefix max
    # [0, k-2]: k0, k1 empty, k2 {1}, k3 {1,-2}, k4 {1,-2,3}
    _row("historically_2_inf", "historically[2, inf] (x > 0)", [INF, INF, 1, -2, -2]),
    # [0, k-3]: k3 {1}, k4 {1,-2}
    _row("once_3_inf", "once[3, inf] (x > 0)", [-INF, -INF, -INF, 1, 1]),
    # ---------------------------------------------------------------- until
    # f = x > 0 = [1, -2, 3, .5, -1], g = y > 2 = [0, -2, -3, 2, -1];
    # value at k = max over k' in window of min(g(k'), f(k) .. f(k'-1))
    # k0: k'0 g0=0; k'1 min(-2, 1)=-2; k'2 min(-3, 1, -2)=-3                        -> 0
    # k1: k'1 -2; k'2 min(-3, -2)=-3; k'3 min(2, -2, 3)=-2                           -> -2
    # k2: k'2 -3; k'3 min(2, 3)=2; k'4 min(-1, 3, .5)=-1                             -> 2
    # k3: k'3 2; k'4 min(-1, .5)=-1                                                  -> 2
    # k4: k'4 -1                                                                     -> -1
    _row("until_0_2", "(x > 0) until[0, 2] (y > 2)", [0, -2, 2, 2, -1]),
    _row("U_alias", "(x > 0) U[0, 2] (y > 2)", [0, -2, 2, 2, -1]),
    # k' in [k+1, k+2]:
    # k0: k'1 min(-2, 1)=-2; k'2 min(-3, 1, -2)=-3                                   -> -2
    # k1: k'2 min(-3, -2)=-3; k'3 min(2, -2, 3)=-2                                   -> -2
    # k2: k'3 min(2, 3)=2; k'4 min(-1, 3, .5)=-1                                     -> 2
    # k3: k'4 min(-1, .5)=-1                                                         -> -1
    # k4: no k' in the trace                                                         -> -inf
    _row("until_1_2", "(x > 0) until[1, 2] (y > 2)", [-2, -2, 2, -1, -INF]),
    _row("until_0_0_is_rhs", "(x > 0) until[0, 0] (y > 2)", [0, -2, -3, 2, -1]),
    # k' in [k+2, 4]:
    # k0: k'2 min(-3, 1, -2)=-3; k'3 min(2, 1, -2, 3)=-2; k'4 min(-1, 1, -2, 3, .5)=-2 -> -2
    # k1: k'3 min(2, -2, 3)=-2; k'4 min(-1, -2, 3, .5)=-2                             -> -2
    # k2: k'4 min(-1, 3, .5)=-1                                                       -> -1
    _row("until_2_inf", "(x > 0) until[2, inf] (y > 2)", [-2, -2, -1, -INF, -INF]),
    # f = a > 0 = [2, 1, 3, -1, 5], g = b > 0 = [-1, -3, 4, -2, 6], unbounded:
    # k0: k'0 -1; k'1 min(-3, 2); k'2 min(4, 2, 1)=1; k'3 <= -2; k'4 min(6, 2, 1, 3, -1)=-1 -> 1
    # k1: k'1 -3; k'2 min(4, 1)=1; k'3 <= -2; k'4 min(6, 1, 3, -1)=-1                     -> 1
    # k2: k'2 4                                                                           -> 4
    # k3: k'3 -2; k'4 min(6, -1)=-1                                                       -> -1
    # k4: k'4 6                                                                           -> 6
    _row("until_unbounded", "(a > 0) until (b > 0)", [1, 1, 4, -1, 6], signals=AB),
    # [0, 1]: k0 max(-1, min(-3, 2)) k1 max(-3, min(4, 1)) k2 max(4, ..) k3 max(-2, min(6, -1)) k4 6
    _row("until_0_1", "(a > 0) until[0, 1] (b > 0)", [-1, 1, 4, -1, 6], signals=AB),
    # k' in [k+1, 4]:
    # k0: k'1 min(-3, 2)=-3; k'2 min(4, 2, 1)=1; k'3 min(-2, ..); k'4 min(6, 2, 1, 3, -1)=-1 -> 1
    # k1: k'2 min(4, 1)=1                                                                  -> 1
    # k2: k'3 min(-2, 3)=-2; k'4 min(6, 3, -1)=-1                                          -> -1
    # k3: k'4 min(6, -1)=-1                                                                -> -1
    # k4: none                                                                             -> -inf
    _row("until_1_inf", "(a > 0) until[1, inf] (b > 0)", [1, 1, -1, -1, -INF], signals=AB),
    # ---------------------------------------------------------------- weak until = until or always[0, b] f
    # f = x > 0 = [1, -2, 3, .5, -1], g = y > 3 = [-1, -3, -4, 1, -2]
    # until[0, 2]: k0 max(-1, min(-3, 1), min(-4, -2)) = -1; k1 max(-3, -4, min(1, -2)) = -2;
    #   k2 max(-4, min(1, 3), min(-2, .5)) = 1; k3 max(1, min(-2, .5)) = 1; k4 -2
    # always[0, 2] f = [-2, -2, -1, -1, -1]; max of the two:
    _row("weak_until_0_2", "(x > 0) wuntil[0, 2] (y > 3)", [-1, -2, 1, 1, -1]),
    # f = x > -3 = [4, 1, 6, 3.5, 2], g = y > 5 = [-3, -5, -6, -1, -4]: until = [-1, -1, -1, -1, -4],
    # always f = [1, 1, 2, 2, 2] (g never comes, but f always holds)
    _row("weak_until_unbounded", "(x > -3) wuntil (y > 5)", [1, 1, 2, 2, 2]),
    # ---------------------------------------------------------------- since
    # f = x > 0 = [1, -2, 3, .5, -1], g = y > 2 = [0, -2, -3, 2, -1];
    # value at k = max over k' in [k-b, k-a] of min(g(k'), f(k'+1) .. f(k))
    # k0: k'0 0                                                                       -> 0
    # k1: k'1 -2; k'0 min(0, -2)=-2                                                   -> -2
    # k2: k'2 -3; k'1 min(-2, 3)=-2; k'0 min(0, -2, 3)=-2                             -> -2
    # k3: k'3 2                                                                       -> 2
    # k4: k'4 -1; k'3 min(2, -1)=-1; k'2 min(-3, ..)=-3                               -> -1
    _row("since_0_2", "(x > 0) since[0, 2] (y > 2)", [0, -2, -2, 2, -1]),
    _row("S_alias", "(x > 0) S[0, 2] (y > 2)", [0, -2, -2, 2, -1]),
    # k' in [k-2, k-1]:
    # k0: none -> -inf; k1: k'0 min(0, -2)=-2; k2: k'1 min(-2, 3), k'0 min(0, -2, 3) -> -2
    # k3: k'2 min(-3, .5)=-3; k'1 min(-2, 3, .5)=-2                                   -> -2
    # k4: k'3 min(2, -1)=-1; k'2 min(-3, .5, -1)=-3                                   -> -1
    _row("since_1_2", "(x > 0) since[1, 2] (y > 2)", [-INF, -2, -2, -2, -1]),
    # f = a > 0 = [2, 1, 3, -1, 5], g = b > 0 = [-1, -3, 4, -2, 6], unbounded:
    # k0 -1; k1 max(-3, min(-1, 1)) = -1; k2 4; k3 max(-2, min(4, -1), ..) = -1; k4 6
    _row("since_unbounded", "(a > 0) since (b > 0)", [-1, -1, 4, -1, 6], signals=AB),
    # k' in [0, k-1]:
    # k1: k'0 min(-1, 1)=-1; k2: k'1 min(-3, 3), k'0 min(-1, 1, 3)=-1 -> -1
    # k3: k'2 min(4, -1)=-1; k4: k'3 min(-2, 5)=-2, k'2 min(4, -1, 5)=-1 -> -1
    _row("since_1_inf", "(a > 0) since[1, inf] (b > 0)", [-INF, -1, -1, -1, -1], signals=AB),
    # ---------------------------------------------------------------- precedence of temporal operators
    # a prefix operator takes the comparison: (always[0,2] x>0) and y>1 = min([-2,-2,-1,-1,-1], y-1=[1,-1,-2,3,0])
    _row("prefix_takes_comparison", "always[0, 2] x > 0 and y > 1", [-2, -2, -2, -1, -1]),
    # until binds tighter than and: min(y, until_0_2) = min([2, 0, -1, 4, 1], [0, -2, 2, 2, -1])
    _row("until_tighter_than_and", "y > 0 and x > 0 until[0, 2] y > 2", [0, -2, -1, 2, -1]),
    # x>0 implies eventually[1,2] y>2: max(-x, ev) with ev[1,2] of g=[0,-2,-3,2,-1] = [-2, 2, 2, -1, -inf]
    _row("implies_eventually", "x > 0 implies eventually[1, 2] (y > 2)", [-1, 2, 2, -0.5, 1]),
    # both sides +inf except at k4 (inf vs -inf): -|inf - inf| := 0, -|inf + inf| = -inf
    # k0..k3: both sides are x[k+1] (finite and equal) -> -|0| = 0; k4: +inf (empty always) vs -inf -> -inf
    _row("iff_of_empty_windows", "always[1, 1] (x > 0) iff eventually[1, 1] (x > 0)", [0, 0, 0, 0, -INF]),
    # ---------------------------------------------------------------- params, defs, macros
    _row("param_in_term", "x > c", [0.5, -2.5, 2.5, 0, -1.5], header="param c = 0.5\n"),       # x - 0.5
    _row("param_in_bound", "always[0, w] (x > 0)", [-2, -2, -1, -1, -1], header="param w = 2\n"),
    _row("param_from_param", "always[0, w2] (x > 0)", [-2, -2, -1, -1, -1],
         header="param w = 1\nparam w2 = w * 2\n"),
    _row("param_in_seconds", "eventually[lo, hi] (x > 0)", [3, 3, 0.5, -1, -INF], dt=0.5,
         header="param lo = 0.5\nparam hi = 2 * lo\n"),                                          # [1, 2] samples
    _row("def_term", "m >= 0", [-1, -2, 4, -3.5, -2], header="def m = x - y\n"),             # x - y
    _row("def_formula", "always[0, 2] pos", [-2, -2, -1, -1, -1], header="def pos = x > 0\n"),
    # in_box(x, -1, 1) = min(x + 1, 1 - x) = min([2, -1, 4, 1.5, 0], [0, 3, -2, .5, 2])
    _row("macro", "in_box(x, -1, 1)", [0, -1, -2, 0.5, 0],
         header="def in_box(a, lo, hi) = a >= lo and a <= hi\n"),
    _row("macro_formula_arg_and_bound", "within(x > 0, 2)", [3, 3, 3, 0.5, -1],
         header="def within(p, t) = eventually[0, t] p\n"),
    # nested macros: sq(d) = d * d; near(a, b) = sq(a - b) <= 1  -> 1 - (x - y)^2
    # (x - y)^2 = [1, 4, 16, 12.25, 4]
    _row("nested_macros", "near(x, y)", [0, -3, -15, -11.25, -3],
         header="def sq(d) = d * d\ndef near(a, b) = sq(a - b) <= 1\n"),
    _row("spec_refers_to_spec", "not base", [-1, 2, -3, -0.5, 1], header="spec base = x > 0\n"),
    # ---------------------------------------------------------------- short traces
    _row("one_sample_future_window", "always[1, 2] (x > 0)", [INF], signals={"x": [5.0]}, check_horizon=False),
    _row("one_sample_eventually", "eventually[0, 2] (x > 0)", [5.0], signals={"x": [5.0]}, check_horizon=False),
    _row("one_sample_until", "(x > 0) until[1, 3] (x > 1)", [-INF], signals={"x": [5.0]}, check_horizon=False),
    _row("one_sample_since", "(x > 0) since (x > 1)", [4.0], signals={"x": [5.0]}),
]

# LogSumExp(k) rows: and = -1/k log(e^-ka + e^-kb), or = 1/k log(e^ka + e^kb), windows flat.
def _lse_max(values, k):
    return math.log(sum(math.exp(k * v) for v in values)) / k


def _lse_min(values, k):
    return -_lse_max([-v for v in values], k)


LOGSUMEXP: list[tuple[Row, float]] = [
    (_row("lse_and", "x > 0 and y > 0", [_lse_min([p, q], 2.0) for p, q in zip(X, Y)]), 2.0),
    (_row("lse_or", "x > 0 or y > 0", [_lse_max([p, q], 2.0) for p, q in zip(X, Y)]), 2.0),
    # always[0,2] on x, flat over the clipped window [k, min(k+2, 4)]
    (_row("lse_always_0_2", "always[0, 2] (x > 0)", [_lse_min(X[k:k + 3], 1.0) for k in range(5)]), 1.0),
    (_row("lse_once_unbounded", "once (x > 0)", [_lse_max(X[:k + 1], 1.0) for k in range(5)]), 1.0),
    # empty windows stay +-inf under the smooth semantics too
    (_row("lse_always_1_1", "always[1, 1] (x > 0)", [-2, 3, 0.5, -1, INF]), 3.0),
    # iff: -max_k(a - b, b - a)
    (_row("lse_iff", "x > 0 iff y > 0", [-_lse_max([p - q, q - p], 2.0) for p, q in zip(X, Y)]), 2.0),
]


def conformance_params(rows: Optional[Sequence[Row]] = None):
    """``pytest.param`` objects with readable ids, for ``@pytest.mark.parametrize("row", ...)``."""
    import pytest

    return [pytest.param(r, id=r.name) for r in (CONFORMANCE if rows is None else rows)]


def load_row(row: Row):
    import stlc

    return stlc.loads(row.spec_text, f"<{row.name}>")


def check_row(row: Row, robustness: Callable, tol: float = 1e-9) -> None:
    """Evaluate ``row`` with ``robustness(doc, spec_name, signals, dt) -> array`` and compare."""
    from naive_monitor import assert_close

    doc = load_row(row)
    actual = robustness(doc, row.spec, row.signals, row.dt)
    flat = [float(v) for v in _flatten(actual)]
    assert_close(flat, row.expected, tol, context=f"{row.name}: {row.spec_text.strip().splitlines()[-1]}")


def numpy_robustness(semantics=None):
    """The reference monitor as a ``robustness`` callable for :func:`check_row`."""
    import stlc

    sem = semantics or stlc.Standard()

    def run(doc, name, signals, dt):
        return doc.robustness(name, signals, dt, semantics=sem, check_horizon=False)

    return run


def backend_robustness(backend: str, semantics=None, **options):
    """An installed backend (``Document.robustness(..., backend=...)``) as a callable for :func:`check_row`;
    its result is converted to floats (casadi DM, torch tensor, ... via ``numpy.asarray``)."""
    import stlc

    sem = semantics or stlc.Standard()

    def run(doc, name, signals, dt):
        return doc.robustness(name, signals, dt, semantics=sem, backend=backend, **options)

    return run


def _flatten(a):
    try:
        import numpy as np

        return np.asarray(a, dtype=float).reshape(-1)
    except Exception:  # pragma: no cover
        return list(a)
