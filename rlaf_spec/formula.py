"""The formula AST: immutable values for LTLf formulas and sequence patterns.

This is the middle of the pipeline ``text -> Formula -> DFA``: the parser
builds these nodes, the reference semantics and the compiler read them.
Nodes are frozen dataclasses, so they hash and compare structurally, and
``str(f)`` prints them in the concrete syntax with as few parentheses as the
precedence ladder allows, so that ``parse(str(f)) == f``.

Precedence, loosest first: ``<->``, ``->`` (right-assoc), ``|``, ``&``,
``U``/``R``/``W`` (right-assoc), unary (``!``, ``X``, ``WX``, ``F``, ``G``).

>>> from rlaf_spec.formula import Atom, And, Until, Eventually
>>> str(And(Atom("a"), Until(Atom("b"), Atom("c"))))
'a & b U c'
>>> str(And(Eventually(Atom("a")), Atom("b")))
'F a & b'
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

__all__ = [
    "Formula", "Atom", "TrueF", "FalseF", "Last", "Not", "Next", "WeakNext",
    "Eventually", "Always", "And", "Or", "Implies", "Iff", "Until", "Release",
    "WeakUntil", "Seq", "AllOf", "Repeat", "TRUE", "FALSE", "LAST",
    "atoms", "is_propositional", "subformulas", "KEYWORDS",
]

#: Lower-case words that cannot be atoms.
KEYWORDS = frozenset(
    {"true", "false", "last", "seq", "all", "repeat",
     "task", "props", "exclusive", "let", "formula"}
)

# Binding strength of each printed level (higher binds tighter).
_IFF, _IMPLIES, _OR, _AND, _UNTIL, _UNARY, _ATOM = range(1, 8)


class Formula:
    """Base class of all formula nodes."""

    _prec: ClassVar[int] = _ATOM

    def children(self) -> tuple[Formula, ...]:
        """The direct sub-formulas, left to right."""
        return ()

    def __str__(self) -> str:
        return _show(self)

    # Operators for building formulas from Python.
    def __and__(self, other: Formula) -> Formula:
        return And(self, other)

    def __or__(self, other: Formula) -> Formula:
        return Or(self, other)

    def __invert__(self) -> Formula:
        return Not(self)


@dataclass(frozen=True, slots=True)
class Atom(Formula):
    """A proposition, e.g. ``wood``."""

    name: str


@dataclass(frozen=True, slots=True)
class TrueF(Formula):
    """The constant ``true``."""


@dataclass(frozen=True, slots=True)
class FalseF(Formula):
    """The constant ``false``."""


@dataclass(frozen=True, slots=True)
class Last(Formula):
    """``last``: holds exactly at the final position of the trace."""


TRUE, FALSE, LAST = TrueF(), FalseF(), Last()


@dataclass(frozen=True, slots=True)
class _Unary(Formula):
    arg: Formula
    _prec: ClassVar[int] = _UNARY
    symbol: ClassVar[str] = "?"

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, slots=True)
class Not(_Unary):
    """``!f``."""

    symbol: ClassVar[str] = "!"


@dataclass(frozen=True, slots=True)
class Next(_Unary):
    """``X f`` (strong next: false at the last position)."""

    symbol: ClassVar[str] = "X"


@dataclass(frozen=True, slots=True)
class WeakNext(_Unary):
    """``WX f`` (weak next: true at the last position)."""

    symbol: ClassVar[str] = "WX"


@dataclass(frozen=True, slots=True)
class Eventually(_Unary):
    """``F f``."""

    symbol: ClassVar[str] = "F"


@dataclass(frozen=True, slots=True)
class Always(_Unary):
    """``G f``."""

    symbol: ClassVar[str] = "G"


@dataclass(frozen=True, slots=True)
class _Binary(Formula):
    left: Formula
    right: Formula
    symbol: ClassVar[str] = "?"
    right_assoc: ClassVar[bool] = False

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


@dataclass(frozen=True, slots=True)
class And(_Binary):
    """``f & g``."""

    symbol: ClassVar[str] = "&"
    _prec: ClassVar[int] = _AND


@dataclass(frozen=True, slots=True)
class Or(_Binary):
    """``f | g``."""

    symbol: ClassVar[str] = "|"
    _prec: ClassVar[int] = _OR


@dataclass(frozen=True, slots=True)
class Implies(_Binary):
    """``f -> g`` (right-associative)."""

    symbol: ClassVar[str] = "->"
    _prec: ClassVar[int] = _IMPLIES
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True)
class Iff(_Binary):
    """``f <-> g``."""

    symbol: ClassVar[str] = "<->"
    _prec: ClassVar[int] = _IFF


@dataclass(frozen=True, slots=True)
class Until(_Binary):
    """``f U g`` (strong until)."""

    symbol: ClassVar[str] = "U"
    _prec: ClassVar[int] = _UNTIL
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True)
class Release(_Binary):
    """``f R g`` (release, the dual of until)."""

    symbol: ClassVar[str] = "R"
    _prec: ClassVar[int] = _UNTIL
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True)
class WeakUntil(_Binary):
    """``f W g == (f U g) | G f``."""

    symbol: ClassVar[str] = "W"
    _prec: ClassVar[int] = _UNTIL
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True)
class Seq(Formula):
    """``seq(p1, ..., pn)``: p1 completes, then strictly later p2, and so on."""

    items: tuple[Formula, ...]

    def children(self) -> tuple[Formula, ...]:
        return self.items


@dataclass(frozen=True, slots=True)
class AllOf(Formula):
    """``all(p1, ..., pn)``: every pi completes, in any order."""

    items: tuple[Formula, ...]

    def children(self) -> tuple[Formula, ...]:
        return self.items


@dataclass(frozen=True, slots=True)
class Repeat(Formula):
    """``repeat(n, p) == seq(p, ..., p)`` with n copies."""

    count: int
    item: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.item,)

    @property
    def expanded(self) -> Seq:
        """The equivalent ``seq`` of ``count`` copies."""
        return Seq((self.item,) * self.count)


_PATTERNS = (Seq, AllOf, Repeat)


def _show(f: Formula) -> str:
    if isinstance(f, Atom):
        return f.name
    if isinstance(f, TrueF):
        return "true"
    if isinstance(f, FalseF):
        return "false"
    if isinstance(f, Last):
        return "last"
    if isinstance(f, _Unary):
        inner = _wrap(f.arg, _UNARY)
        # `!a` reads best tight; word operators need a space.
        sep = "" if f.symbol == "!" else " "
        return f"{f.symbol}{sep}{inner}"
    if isinstance(f, _Binary):
        p = f._prec
        # The side that cannot take an operand of the same level gets parens.
        left_min = p + 1 if f.right_assoc else p
        right_min = p if f.right_assoc else p + 1
        return f"{_wrap(f.left, left_min)} {f.symbol} {_wrap(f.right, right_min)}"
    if isinstance(f, Seq):
        return "seq(" + ", ".join(_show(i) for i in f.items) + ")"
    if isinstance(f, AllOf):
        return "all(" + ", ".join(_show(i) for i in f.items) + ")"
    if isinstance(f, Repeat):
        return f"repeat({f.count}, {_show(f.item)})"
    raise TypeError(f"not a formula: {f!r}")


def _wrap(f: Formula, min_prec: int) -> str:
    s = _show(f)
    return s if f._prec >= min_prec else f"({s})"


def subformulas(f: Formula) -> list[Formula]:
    """All sub-formulas of ``f`` (``f`` included), each once, children first."""
    seen: dict[Formula, None] = {}

    def visit(g: Formula) -> None:
        if g in seen:
            return
        for c in g.children():
            visit(c)
        seen[g] = None

    visit(f)
    return list(seen)


def atoms(f: Formula) -> frozenset[str]:
    """The proposition names that occur in ``f``.

    >>> sorted(atoms(And(Atom("b"), Eventually(Atom("a")))))
    ['a', 'b']
    """
    return frozenset(g.name for g in subformulas(f) if isinstance(g, Atom))


_BOOLEAN = (Atom, TrueF, FalseF, Not, And, Or, Implies, Iff)


def is_propositional(f: Formula) -> bool:
    """True when ``f`` uses only atoms, constants and boolean connectives.

    ``last`` is not propositional: it talks about the position in the trace.
    """
    return all(isinstance(g, _BOOLEAN) for g in subformulas(f))


def is_pattern(f: Formula) -> bool:
    """True for ``seq``/``all``/``repeat`` nodes."""
    return isinstance(f, _PATTERNS)
