"""Guards: the propositional formulas on DFA edges, read and written as text.

A guard is written in the propositional part of the formula syntax (DESIGN
2.1): atoms, ``true``, ``false``, ``!``/``~``, ``&``/``&&``, ``|``/``||``,
``->`` (right-associative), ``<->``, parentheses.  :func:`parse_guard`
reads one into a BDD with an operator-precedence (shunting-yard) reader of
its own, so that the DFA value and its JSON form do not depend on the
language's parser, and so that a hostile guard costs time linear in its
length and no recursion.  :func:`show_cover` writes a cover (a sum of
products) as a guard.

>>> from rlaf_spec.bdd import BDD
>>> m = BDD()
>>> u = parse_guard(m, "a & !(b | c) -> c", {"a": 0, "b": 1, "c": 2})
>>> show_cover(("a", "b", "c"), m.isop(u, u))
'!a | b | c'
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from rlaf_spec.bdd import BDD, FALSE, TRUE, Cube
from rlaf_spec.errors import SpecError

__all__ = ["parse_guard", "show_cover", "literals", "ATOM"]

#: What a proposition's name looks like (as in the formula syntax).
ATOM = re.compile(r"[a-z_][a-z0-9_]*\Z")

_TOKEN = re.compile(r"\s*(?:(<->)|(->)|(&&?)|(\|\|?)|([!~])|(\()|(\))|([a-z_][a-z0-9_]*)|(\S))")
# Binary operators: precedence (higher binds tighter) and right-associativity.
_BINARY = {"<->": (1, False), "->": (2, True), "|": (3, False), "&": (4, False)}
_NOT = 5


def parse_guard(m: BDD, text: str, var: Mapping[str, int]) -> int:
    """The BDD (in ``m``) of the guard ``text``; ``var`` maps each proposition to its variable.

    Raises :class:`SpecError`, with the column, on anything that is not a
    propositional formula over ``var``'s propositions.
    """
    dnf = _dnf(m, text, var)
    if dnf is not None:
        return dnf
    operands: list[int] = []
    ops: list[tuple[str, int]] = []  # (operator or "(", column)
    expect_operand = True
    pos = 0

    def fail(message: str, column: int) -> SpecError:
        return SpecError(f"guard `{text[:60]}`: {message} at column {column}")

    def reduce(op: str) -> None:
        if op == "!":
            operands.append(m.not_(operands.pop()))
            return
        b, a = operands.pop(), operands.pop()
        if op == "&":
            operands.append(m.and_(a, b))
        elif op == "|":
            operands.append(m.or_(a, b))
        elif op == "->":
            operands.append(m.or_(m.not_(a), b))
        else:
            operands.append(m.iff(a, b))

    while True:
        match = _TOKEN.match(text, pos)
        if match is None:  # only blanks are left
            break
        column = match.start(match.lastindex or 0) + 1
        pos = match.end()
        kind = match.lastindex
        tok = match.group(kind or 0)
        if kind == 9:
            raise fail(f"unexpected `{tok}`", column)
        if expect_operand:
            if kind == 8:
                if tok == "true":
                    operands.append(TRUE)
                elif tok == "false":
                    operands.append(FALSE)
                elif tok in var:
                    operands.append(m.var(var[tok]))
                else:
                    raise fail(f"`{tok}` is not among the props", column)
                expect_operand = False
            elif kind == 5:
                ops.append(("!", column))
            elif kind == 6:
                ops.append(("(", column))
            else:
                raise fail(f"expected a proposition, `!` or `(`, found `{tok}`", column)
            continue
        if kind == 7:
            while ops and ops[-1][0] != "(":
                reduce(ops.pop()[0])
            if not ops:
                raise fail("unbalanced `)`", column)
            ops.pop()
            continue
        if kind not in (1, 2, 3, 4):
            raise fail(f"expected an operator or `)`, found `{tok}`", column)
        op = tok[0] if kind in (3, 4) else tok
        prec, right = _BINARY[op]
        while ops and ops[-1][0] != "(":
            top = ops[-1][0]
            top_prec = _NOT if top == "!" else _BINARY[top][0]
            if top_prec > prec or (top_prec == prec and not right):
                reduce(ops.pop()[0])
            else:
                break
        ops.append((op, column))
        expect_operand = True
    if expect_operand:
        raise fail("the guard is empty or ends with an operator", len(text) + 1)
    while ops:
        op, column = ops.pop()
        if op == "(":
            raise fail("missing `)` for this `(`", column)
        reduce(op)
    return operands[0]


_DNF = re.compile(r"!?[a-z_][a-z0-9_]*(?: & !?[a-z_][a-z0-9_]*)*"
                  r"(?: \| !?[a-z_][a-z0-9_]*(?: & !?[a-z_][a-z0-9_]*)*)*\Z")


def _dnf(m: BDD, text: str, var: Mapping[str, int]) -> int | None:
    """The BDD of a guard in the form :func:`show_cover` writes, else None.

    The common case of JSON written by rlaf: each cube is built bottom-up in
    one pass, with no operator parsing.
    """
    if text == "true":
        return TRUE
    if text == "false":
        return FALSE
    if not _DNF.match(text):
        return None
    cubes: list[int] = []
    for term in text.split(" | "):
        lits: dict[int, bool] = {}
        for lit in term.split(" & "):
            neg = lit[0] == "!"
            name = lit[1:] if neg else lit
            v = var.get(name)
            if v is None or name in ("true", "false"):
                return None  # let the full reader say what is wrong
            if lits.setdefault(v, not neg) == neg:
                lits[v] = not neg
                break  # a & !a: this cube is empty
        else:
            cube = TRUE
            for v in sorted(lits, reverse=True):
                cube = m.mk(v, FALSE, cube) if lits[v] else m.mk(v, cube, FALSE)
            cubes.append(cube)
    # A balanced tree of disjunctions: each one meets operands of similar size,
    # where adding the cubes one by one would rebuild the growing sum each time.
    while len(cubes) > 1:
        cubes = [m.or_(cubes[i], cubes[i + 1]) if i + 1 < len(cubes) else cubes[i]
                 for i in range(0, len(cubes), 2)]
    return cubes[0] if cubes else FALSE


def literals(props: Sequence[str]) -> tuple[Sequence[str], Sequence[str]]:
    """``(negative, positive)`` literal texts per proposition index, for :func:`show_cover`."""
    return ["!" + p for p in props], props


def show_cover(props: Sequence[str], cover: Sequence[Cube],
               lits: tuple[Sequence[str], Sequence[str]] | None = None) -> str:
    """A cover (cubes of ``(prop index, value)``) as guard text, e.g. ``a & !b | c``."""
    if not cover:
        return "false"
    lits = lits or literals(props)
    terms = []
    for cube in cover:
        if not cube:
            return "true"
        terms.append(" & ".join([lits[val][v] for v, val in sorted(cube)]))
    return " | ".join(terms)
