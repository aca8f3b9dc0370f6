"""Term helpers of the generated per-sample code: float arithmetic exactly as the offline monitor does it."""

from __future__ import annotations

import math

from ..lowering import integer_power

INF = math.inf
NAN = math.nan


def min2(x, y):
    return x if x < y else y


def max2(x, y):
    return x if x > y else y


def power(x, k):
    """``x ^ k`` exactly as the offline monitor computes it (:func:`stlc.lowering.integer_power`);
    ``0 ^ -k`` is a division by zero, undefined."""
    if k >= 0:
        return integer_power(x, k)
    p = integer_power(x, -k)
    return 1.0 / p if p else NAN


def sqrt(x):
    return math.sqrt(x) if x >= 0 else NAN


def fmin(x, y):
    """numpy's ``minimum``: NaN-propagating."""
    return x if x <= y else (y if y < x else NAN)


def fmax(x, y):
    return x if x >= y else (y if y > x else NAN)


def is_literal(code: str) -> bool:
    return not code.isidentifier() or code in ("INF", "NAN")


def literal(value: float) -> str:
    value = float(value)
    if math.isinf(value):
        return "INF" if value > 0 else "(-INF)"
    if math.isnan(value):
        return "NAN"
    return repr(value)
