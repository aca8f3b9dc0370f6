"""The one intermediate representation of stlc.

Every node is a frozen, slotted dataclass carrying a source :class:`Span`. Spans are excluded from
equality and hashing, so two formulas that print alike compare equal: golden tests, memoisation
and sub-formula sharing (the cvxpy encoding, the casadi graph) come for free.

The tree has two layers that share these classes:

* the *surface* layer, what the parser builds: it may hold :class:`Name` (an unresolved
  identifier), :class:`Apply` (a macro call), :class:`Compare`, :class:`Implies` and intervals whose
  bounds are unresolved terms;
* the *core* layer, what the passes leave (:mod:`stlc.passes`): terms over :class:`SignalRef`,
  :class:`ParamRef` and :class:`Const`; formulas over :class:`Predicate` (``term >= 0``),
  :class:`BoolConst`, :class:`Not`, :class:`And`, :class:`Or`, :class:`Iff`, the four unary
  temporal operators and the two binary ones. Interval bounds are then numbers of seconds, and
  after :func:`stlc.passes.discretise` whole numbers of samples.

Robustness is defined on the core layer (see :mod:`stlc.semantics` for the exact conventions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Tuple, Union


@dataclass(frozen=True, slots=True)
class Span:
    """A region of a source file: 1-based line and column of the first character, and the
    character offsets ``[start, end)`` into the text."""

    file: str = "<string>"
    line: int = 0
    column: int = 0
    start: int = 0
    end: int = 0

    def __bool__(self) -> bool:
        return self.line > 0


NOSPAN = Span()


def _span() -> Span:
    return field(default=NOSPAN, compare=False, repr=False)


def _cached() -> Optional[int]:
    return field(default=None, init=False, compare=False, repr=False)


class Node:
    """Base of every IR node."""

    __slots__ = ()

    def children(self) -> tuple["Node", ...]:
        out = []
        for name in self.__dataclass_fields__:  # type: ignore[attr-defined]
            value = getattr(self, name)
            if isinstance(value, Node):
                out.append(value)
            elif isinstance(value, tuple):
                out.extend(v for v in value if isinstance(v, Node))
        return tuple(out)


# --------------------------------------------------------------------------- terms


class Term(Node):
    __slots__ = ()


@dataclass(frozen=True, slots=True)
class Const(Term):
    value: float
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Name(Term):
    """An identifier before name resolution (signal, param, def, or a macro's argument)."""

    name: str
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class SignalRef(Term):
    name: str
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class ParamRef(Term):
    name: str
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Neg(Term):
    arg: Term
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class BinOp(Term):
    """``lhs op rhs`` with ``op`` one of ``+ - * /``."""

    op: str
    lhs: Term
    rhs: Term
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Pow(Term):
    """``base ^ exponent`` with a whole-number exponent (negative allowed)."""

    base: Term
    exponent: int
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Call(Term):
    """A built-in function (``abs``, ``sqrt``, ``min``, ``max``) or, in the core, an ``extern``."""

    func: str
    args: Tuple[Node, ...]
    span: Span = _span()
    _hash: Optional[int] = _cached()


# --------------------------------------------------------------------------- formulas


class Formula(Node):
    __slots__ = ()


@dataclass(frozen=True, slots=True)
class BoolConst(Formula):
    value: bool
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Compare(Formula):
    """Surface predicate ``lhs op rhs`` with op in ``< <= > >=``; desugars to a :class:`Predicate`."""

    op: str
    lhs: Term
    rhs: Term
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Predicate(Formula):
    """Core atom ``term >= 0``; its robustness is ``term``."""

    term: Term
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Not(Formula):
    arg: Formula
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class And(Formula):
    args: Tuple[Formula, ...]
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Or(Formula):
    args: Tuple[Formula, ...]
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Implies(Formula):
    lhs: Formula
    rhs: Formula
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Iff(Formula):
    """``lhs iff rhs``: robustness ``-|rho(lhs) - rho(rhs)|`` (rtamt's convention)."""

    lhs: Formula
    rhs: Formula
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Apply(Node):
    """Surface call of a parametric ``def`` macro (or of a built-in/extern, decided by resolution)."""

    func: str
    args: Tuple[Node, ...]
    span: Span = _span()
    _hash: Optional[int] = _cached()


Bound = Union[Term, float, int, None]


@dataclass(frozen=True, slots=True)
class Interval(Node):
    """Closed interval ``[lo, hi]``. ``hi is None`` means unbounded (``inf``).

    Surface: bounds are terms (numbers or params, seconds). Core: floats in seconds.
    Discretised: ints in samples.
    """

    lo: Bound
    hi: Bound
    span: Span = _span()
    _hash: Optional[int] = _cached()

    @property
    def bounded(self) -> bool:
        return self.hi is not None

    def children(self) -> tuple[Node, ...]:
        return tuple(b for b in (self.lo, self.hi) if isinstance(b, Node))


UNBOUNDED = Interval(0.0, None)


class Temporal(Formula):
    """Base of the temporal operators; ``future`` tells the direction of the window."""

    __slots__ = ()
    future: bool = True


@dataclass(frozen=True, slots=True)
class Always(Temporal):
    arg: Formula
    interval: Interval = UNBOUNDED
    span: Span = _span()
    _hash: Optional[int] = _cached()
    keyword = "always"
    future = True


@dataclass(frozen=True, slots=True)
class Eventually(Temporal):
    arg: Formula
    interval: Interval = UNBOUNDED
    span: Span = _span()
    _hash: Optional[int] = _cached()
    keyword = "eventually"
    future = True


@dataclass(frozen=True, slots=True)
class Historically(Temporal):
    arg: Formula
    interval: Interval = UNBOUNDED
    span: Span = _span()
    _hash: Optional[int] = _cached()
    keyword = "historically"
    future = False


@dataclass(frozen=True, slots=True)
class Once(Temporal):
    arg: Formula
    interval: Interval = UNBOUNDED
    span: Span = _span()
    _hash: Optional[int] = _cached()
    keyword = "once"
    future = False


@dataclass(frozen=True, slots=True)
class Until(Temporal):
    lhs: Formula
    rhs: Formula
    interval: Interval = UNBOUNDED
    span: Span = _span()
    _hash: Optional[int] = _cached()
    keyword = "until"
    future = True


@dataclass(frozen=True, slots=True)
class WeakUntil(Until):
    """Surface only: ``f wuntil[a, b] g``, ``g`` need not come if ``f`` holds throughout. The
    elaborator rewrites it as ``(f until[a, b] g) or always[0, b] f``."""

    keyword = "wuntil"


@dataclass(frozen=True, slots=True)
class Since(Temporal):
    lhs: Formula
    rhs: Formula
    interval: Interval = UNBOUNDED
    span: Span = _span()
    _hash: Optional[int] = _cached()
    keyword = "since"
    future = False


# --------------------------------------------------------------------------- declarations


@dataclass(frozen=True, slots=True)
class SignalDecl(Node):
    name: str
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class ParamDecl(Node):
    name: str
    value: Term
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Def(Node):
    """``def name(params) = body``; ``params`` is empty for a named term or formula."""

    name: str
    params: Tuple[str, ...]
    body: Node
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Extern(Node):
    """``extern def name(a, b)``: a real-valued function implemented per backend in Python."""

    name: str
    params: Tuple[str, ...]
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class SpecDecl(Node):
    name: str
    body: Formula
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Import(Node):
    path: str
    span: Span = _span()
    _hash: Optional[int] = _cached()


@dataclass(frozen=True, slots=True)
class Module(Node):
    """One parsed file: its declarations in source order."""

    items: Tuple[Node, ...]
    file: str = "<string>"
    span: Span = _span()
    _hash: Optional[int] = _cached()


def is_formula(node: Node) -> bool:
    return isinstance(node, Formula)


def replace_span(node: Node, span: Span) -> Node:
    import dataclasses

    return dataclasses.replace(node, span=span)  # type: ignore[type-var]


INF = math.inf


def _cached_hash(self) -> int:
    # Nodes are immutable, so the structural hash is computed once: memo tables keyed by nodes
    # (the lowering's sharing, set walks) would otherwise re-hash whole sub-trees at every lookup.
    h = self._hash
    if h is None:
        h = hash((type(self).__name__, *(getattr(self, f.name) for f in _compared_fields(type(self)))))
        object.__setattr__(self, "_hash", h)
    return h


def _compared_fields(cls):
    import dataclasses

    cached = _FIELDS.get(cls)
    if cached is None:
        cached = _FIELDS[cls] = tuple(f for f in dataclasses.fields(cls) if f.compare)
    return cached


_FIELDS: dict = {}


def _install_hash(cls) -> None:
    for sub in cls.__subclasses__():
        if "__dataclass_fields__" in sub.__dict__:
            sub.__hash__ = _cached_hash
        _install_hash(sub)


_install_hash(Node)
