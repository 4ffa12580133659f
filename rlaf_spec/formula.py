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
    """Base class of all formula nodes.

    Hashing and equality are structural but never recursive: each node
    computes its hash once, from its children's, when it is built, and
    ``==`` walks both trees with an explicit stack.  So formulas nested
    100,000 deep hash, compare and print without touching Python's
    recursion limit.
    """

    __slots__ = ("_hash",)
    _hash: int
    _prec: ClassVar[int] = _ATOM

    def __post_init__(self) -> None:
        h = hash((type(self).__name__, *(
            c._hash if isinstance(c, Formula) else
            tuple(i._hash for i in c) if isinstance(c, tuple) else c
            for c in self._fields())))
        object.__setattr__(self, "_hash", h)

    def _fields(self) -> tuple[object, ...]:
        return tuple(getattr(self, f) for f in self.__match_args__)  # type: ignore[attr-defined]

    def children(self) -> tuple[Formula, ...]:
        """The direct sub-formulas, left to right."""
        return ()

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Formula):
            return NotImplemented
        stack = [(self, other)]
        while stack:
            f, g = stack.pop()
            if f is g:
                continue
            if type(f) is not type(g) or f._hash != g._hash:
                return False
            for a, b in zip(f._fields(), g._fields(), strict=True):
                if isinstance(a, Formula):
                    stack.append((a, b))  # type: ignore[arg-type]
                elif isinstance(a, tuple):
                    if not isinstance(b, tuple) or len(a) != len(b):
                        return False
                    stack.extend(zip(a, b, strict=True))
                elif a != b:
                    return False
        return True

    def __str__(self) -> str:
        return _show(self)

    def __repr__(self) -> str:
        return f"{type(self).__name__}<{_show(self)}>"

    # Operators for building formulas from Python.
    def __and__(self, other: Formula) -> Formula:
        return And(self, other)

    def __or__(self, other: Formula) -> Formula:
        return Or(self, other)

    def __invert__(self) -> Formula:
        return Not(self)


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Atom(Formula):
    """A proposition, e.g. ``wood``."""

    name: str


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class TrueF(Formula):
    """The constant ``true``."""


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class FalseF(Formula):
    """The constant ``false``."""


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Last(Formula):
    """``last``: holds exactly at the final position of the trace."""


TRUE, FALSE, LAST = TrueF(), FalseF(), Last()


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class _Unary(Formula):
    arg: Formula
    _prec: ClassVar[int] = _UNARY
    symbol: ClassVar[str] = "?"

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Not(_Unary):
    """``!f``."""

    symbol: ClassVar[str] = "!"


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Next(_Unary):
    """``X f`` (strong next: false at the last position)."""

    symbol: ClassVar[str] = "X"


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class WeakNext(_Unary):
    """``WX f`` (weak next: true at the last position)."""

    symbol: ClassVar[str] = "WX"


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Eventually(_Unary):
    """``F f``."""

    symbol: ClassVar[str] = "F"


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Always(_Unary):
    """``G f``."""

    symbol: ClassVar[str] = "G"


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class _Binary(Formula):
    left: Formula
    right: Formula
    symbol: ClassVar[str] = "?"
    right_assoc: ClassVar[bool] = False

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class And(_Binary):
    """``f & g``."""

    symbol: ClassVar[str] = "&"
    _prec: ClassVar[int] = _AND


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Or(_Binary):
    """``f | g``."""

    symbol: ClassVar[str] = "|"
    _prec: ClassVar[int] = _OR


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Implies(_Binary):
    """``f -> g`` (right-associative)."""

    symbol: ClassVar[str] = "->"
    _prec: ClassVar[int] = _IMPLIES
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Iff(_Binary):
    """``f <-> g``."""

    symbol: ClassVar[str] = "<->"
    _prec: ClassVar[int] = _IFF


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Until(_Binary):
    """``f U g`` (strong until)."""

    symbol: ClassVar[str] = "U"
    _prec: ClassVar[int] = _UNTIL
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Release(_Binary):
    """``f R g`` (release, the dual of until)."""

    symbol: ClassVar[str] = "R"
    _prec: ClassVar[int] = _UNTIL
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class WeakUntil(_Binary):
    """``f W g == (f U g) | G f``."""

    symbol: ClassVar[str] = "W"
    _prec: ClassVar[int] = _UNTIL
    right_assoc: ClassVar[bool] = True


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class Seq(Formula):
    """``seq(p1, ..., pn)``: p1 completes, then strictly later p2, and so on."""

    items: tuple[Formula, ...]

    def children(self) -> tuple[Formula, ...]:
        return self.items


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class AllOf(Formula):
    """``all(p1, ..., pn)``: every pi completes, in any order."""

    items: tuple[Formula, ...]

    def children(self) -> tuple[Formula, ...]:
        return self.items


@dataclass(frozen=True, slots=True, eq=False, repr=False)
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
    # An explicit stack of pending pieces (strings, or formulas still to
    # print at a minimum precedence) so that deep nesting neither recurses
    # nor re-copies partial strings.
    out: list[str] = []
    stack: list[str | tuple[Formula, int]] = [(f, 0)]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.append(item)
            continue
        g, min_prec = item
        if g._prec < min_prec:
            stack += [")", (g, 0)]
            out.append("(")
            continue
        if isinstance(g, Atom):
            out.append(g.name)
        elif isinstance(g, TrueF):
            out.append("true")
        elif isinstance(g, FalseF):
            out.append("false")
        elif isinstance(g, Last):
            out.append("last")
        elif isinstance(g, _Unary):
            # `!a` reads best tight; word operators need a space.
            out.append(g.symbol if g.symbol == "!" else g.symbol + " ")
            stack.append((g.arg, _UNARY))
        elif isinstance(g, _Binary):
            p = g._prec
            # The side that cannot take an operand of the same level gets parens.
            left_min = p + 1 if g.right_assoc else p
            right_min = p if g.right_assoc else p + 1
            stack += [(g.right, right_min), f" {g.symbol} ", (g.left, left_min)]
        elif isinstance(g, Seq | AllOf):
            out.append("seq(" if isinstance(g, Seq) else "all(")
            stack.append(")")
            for k in range(len(g.items) - 1, -1, -1):
                stack.append((g.items[k], 0))
                if k:
                    stack.append(", ")
        elif isinstance(g, Repeat):
            out.append(f"repeat({g.count}, ")
            stack += [")", (g.item, 0)]
        else:
            raise TypeError(f"not a formula: {g!r}")
    return "".join(out)


def subformulas(f: Formula) -> list[Formula]:
    """All sub-formulas of ``f`` (``f`` included), each once, children first."""
    seen: dict[Formula, None] = {}
    entered: set[Formula] = set()
    stack = [f]
    while stack:
        g = stack[-1]
        if g in seen:
            stack.pop()
        elif g in entered:
            seen[g] = None
            stack.pop()
        else:
            entered.add(g)
            stack.extend(c for c in reversed(g.children()) if c not in seen)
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
