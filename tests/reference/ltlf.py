"""An independent reading of the spec language, for the reference cross-check.

Deliberately shares no code with ``rlaf_spec``: a parser of the formula syntax
of DESIGN 2.1 (plus the sequence sugar of 2.2), the expansion of the sugar
into plain LTLf, a printer into ltlf2dfa's syntax, and a direct evaluator of
the finite-trace semantics. Standard library only, because it runs in both
virtual environments: the reference worker (``.venv-ref``, where ltlf2dfa's
``lark`` lives) imports it to translate formulas, and the client and tests
(main ``.venv``) use the evaluator to decide who is right on a disagreement.

Formulas are nested tuples: ``("atom", name)``, ``("true",)``, ``("false",)``,
``("last",)``, ``(op, f)`` for ``op`` in ``!``, ``X``, ``WX``, ``F``, ``G``,
``(op, f, g)`` for ``op`` in ``&``, ``|``, ``->``, ``<->``, ``U``, ``R``, ``W``,
``("seq", items)``, ``("all", items)``, ``("repeat", n, item)``.

>>> f = parse("a & b U c -> d")
>>> f
('->', ('&', ('atom', 'a'), ('U', ('atom', 'b'), ('atom', 'c'))), ('atom', 'd'))
>>> to_ltlf2dfa(expand(parse("seq(a, b)")), ["a", "b"])
'F((p0 & X(F(p1))))'
>>> holds(parse("a W b"), [{"a"}, {"a"}])
True
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from functools import cache

Formula = tuple  # a nested tuple, see the module docstring

UNARY = ("!", "X", "WX", "F", "G")
BINARY = ("&", "|", "->", "<->", "U", "R", "W")
KEYWORDS = frozenset({"true", "false", "last", "seq", "all", "repeat"})

_TOKEN = re.compile(
    r"\s*(?:(?P<num>\d+)|(?P<ident>[a-z_][a-z0-9_]*)|(?P<op>WX|[XFGURW])(?![a-z0-9_])"
    r"|(?P<sym><->|->|&&|\|\||[!~&|(),]))"
)


class FormulaSyntaxError(ValueError):
    """The text is not a formula of DESIGN 2.1/2.2."""


def _tokens(text: str) -> list[tuple[str, str, int]]:
    out, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise FormulaSyntaxError(f"unexpected character at {pos}: {text[pos:pos + 10]!r}")
        kind = m.lastgroup
        assert kind is not None
        value = m.group(kind)
        value = {"&&": "&", "||": "|", "~": "!"}.get(value, value)
        out.append((kind, value, m.start(kind)))
        pos = m.end()
    out.append(("end", "", len(text)))
    return out


class _Parser:
    """Recursive descent over the precedence ladder of DESIGN 2.1."""

    def __init__(self, text: str) -> None:
        self.toks = _tokens(text)
        self.i = 0

    def peek(self) -> str:
        return self.toks[self.i][1] if self.toks[self.i][0] != "end" else ""

    def take(self, expected: str | None = None) -> tuple[str, str, int]:
        tok = self.toks[self.i]
        if expected is not None and tok[1] != expected:
            raise FormulaSyntaxError(f"expected {expected!r} at {tok[2]}, found {tok[1]!r}")
        self.i += 1
        return tok

    def formula(self) -> Formula:
        f = self.implies()
        while self.peek() == "<->":
            self.take()
            f = ("<->", f, self.implies())
        return f

    def implies(self) -> Formula:
        f = self.disj()
        if self.peek() == "->":
            self.take()
            return ("->", f, self.implies())
        return f

    def disj(self) -> Formula:
        f = self.conj()
        while self.peek() == "|":
            self.take()
            f = ("|", f, self.conj())
        return f

    def conj(self) -> Formula:
        f = self.until()
        while self.peek() == "&":
            self.take()
            f = ("&", f, self.until())
        return f

    def until(self) -> Formula:
        f = self.unary()
        if self.peek() in ("U", "R", "W") and self.toks[self.i][0] == "op":
            op = self.take()[1]
            return (op, f, self.until())
        return f

    def unary(self) -> Formula:
        kind, value, pos = self.toks[self.i]
        if value in ("!", "X", "WX", "F", "G") and kind in ("sym", "op"):
            self.take()
            return (value, self.unary())
        return self.primary()

    def primary(self) -> Formula:
        kind, value, pos = self.take()
        if value == "(" and kind == "sym":
            f = self.formula()
            self.take(")")
            return f
        if kind != "ident":
            raise FormulaSyntaxError(f"expected a formula at {pos}, found {value!r}")
        if value in ("true", "false", "last"):
            return (value,)
        if value in ("seq", "all"):
            self.take("(")
            items = [self.formula()]
            while self.peek() == ",":
                self.take()
                items.append(self.formula())
            self.take(")")
            return (value, tuple(items))
        if value == "repeat":
            self.take("(")
            kind, num, pos = self.take()
            if kind != "num" or int(num) < 1:
                raise FormulaSyntaxError(f"repeat needs a count >= 1 at {pos}")
            self.take(",")
            item = self.formula()
            self.take(")")
            return ("repeat", int(num), item)
        return ("atom", value)


def parse(text: str) -> Formula:
    """Parse a formula in our syntax (DESIGN 2.1, with the 2.2 sugar)."""
    p = _Parser(text)
    f = p.formula()
    if p.toks[p.i][0] != "end":
        raise FormulaSyntaxError(f"unexpected {p.toks[p.i][1]!r} at {p.toks[p.i][2]}")
    return f


def atoms(f: Formula) -> set[str]:
    """The atom names of ``f``."""
    if f[0] == "atom":
        return {f[1]}
    if f[0] in ("seq", "all"):
        return set().union(*(atoms(g) for g in f[1]))
    if f[0] == "repeat":
        return atoms(f[2])
    return set().union(*(atoms(g) for g in f[1:] if isinstance(g, tuple)))


def _is_propositional(f: Formula) -> bool:
    if f[0] in ("atom", "true", "false"):
        return True
    if f[0] in ("!", "&", "|", "->", "<->"):
        return all(_is_propositional(g) for g in f[1:])
    return False


def _complete_then(p: Formula, then: Formula) -> Formula:
    """Plain LTLf for "pattern ``p`` started here completes, and ``then`` holds there".

    Valid because ``then`` is always downward closed (if it holds at a
    completion point it holds at every earlier one): it is ``true`` or
    ``X`` of a pattern start, and a pattern started earlier can complete
    wherever one started later can. So only the earliest completion matters;
    ``all`` completes (earliest) at the max of its members' earliest
    completions, which makes it the conjunction of its members.
    """
    if p[0] == "seq":
        items = p[1]
        if len(items) == 1:
            return _complete_then(items[0], then)
        return _complete_then(items[0], ("X", _complete_then(("seq", items[1:]), then)))
    if p[0] == "all":
        out = None
        for item in p[1]:
            g = _complete_then(item, then)
            out = g if out is None else ("&", out, g)
        assert out is not None
        return out
    if p[0] == "repeat":
        return _complete_then(("seq", (p[2],) * p[1]), then)
    if not _is_propositional(p):
        raise FormulaSyntaxError(f"a pattern item must be propositional or a pattern: {p!r}")
    return ("F", expand(p) if then == ("true",) else ("&", expand(p), then))


def expand(f: Formula) -> Formula:
    """Replace the sequence sugar by plain LTLf (DESIGN 2.2)."""
    if f[0] in ("seq", "all", "repeat"):
        return _complete_then(f, ("true",))
    if f[0] in UNARY:
        return (f[0], expand(f[1]))
    if f[0] in BINARY:
        return (f[0], expand(f[1]), expand(f[2]))
    return f


def to_ltlf2dfa(f: Formula, props: Sequence[str], compact: bool = False) -> str:
    """Print a sugar-free formula in ltlf2dfa's syntax, fully parenthesised.

    ltlf2dfa's grammar differs from ours in precedence (its ``U`` binds looser
    than ``R``, both tighter than ``&``) and associativity (its ``->`` is
    left-associative), so every binary node gets parentheses. Atoms are
    renamed ``p0``, ``p1``, ... by their index in ``props``: ltlf2dfa's lexer
    reads a leading ``last`` of an atom as the keyword and MONA upper-cases
    the names, and indices sidestep both. ``W`` is rewritten as
    ``(a U b) | G a`` because ltlf2dfa has no weak until.

    ``compact`` also rewrites ``G``, ``R``, ``->`` and ``<->`` through
    negation, ``F`` and ``U``. ltlf2dfa's MONA encoding copies the operand of
    every ``G``/``R`` twice, and its ``->`` goes through a negation normal
    form that turns ``F`` into ``R``, so nested ones grow exponentially (12
    nested ``F`` under ``->``: a 1 MB MONA formula that crashes MONA); a
    negation it passes to MONA as is.
    """
    index = {p: i for i, p in enumerate(props)}

    def show(g: Formula) -> str:
        op = g[0]
        if op == "atom":
            if g[1] not in index:
                raise ValueError(f"atom {g[1]!r} is not among the props {list(props)}")
            return f"p{index[g[1]]}"
        if op in ("true", "false", "last"):
            return op
        if compact and op == "G":
            return f"!(F(!({show(g[1])})))"
        if op in UNARY:
            return f"{op}({show(g[1])})"
        if op == "W":
            a, b = show(g[1]), show(g[2])
            always_a = f"!(F(!({a})))" if compact else f"G({a})"
            return f"(({a} U {b}) | {always_a})"
        if compact and op == "R":
            return f"!((!({show(g[1])}) U !({show(g[2])})))"
        if compact and op == "->":
            return f"(!({show(g[1])}) | {show(g[2])})"
        if compact and op == "<->":
            a, b = show(g[1]), show(g[2])
            return f"((!({a}) | {b}) & ({a} | !({b})))"
        if op in BINARY:
            return f"({show(g[1])} {op} {show(g[2])})"
        raise ValueError(f"sugar must be expanded first: {op}")

    return show(f)


# --- direct semantics, for deciding disagreements -------------------------------------------


def holds(f: Formula, trace: Sequence[Iterable[str]], i: int = 0) -> bool:
    """Does the non-empty finite ``trace`` satisfy ``f`` at position ``i``?

    The textbook LTLf semantics (De Giacomo & Vardi 2013) and, for patterns,
    the completion semantics of DESIGN 2.2, evaluated literally (no
    expansion), so it is an independent third opinion.
    """
    if not trace:
        raise ValueError("LTLf traces are non-empty")
    letters = tuple(frozenset(x) for x in trace)
    n = len(letters)

    @cache
    def at(g: Formula, j: int) -> bool:
        op = g[0]
        if op == "atom":
            return g[1] in letters[j]
        if op == "true":
            return True
        if op == "false":
            return False
        if op == "last":
            return j == n - 1
        if op == "!":
            return not at(g[1], j)
        if op == "X":
            return j + 1 < n and at(g[1], j + 1)
        if op == "WX":
            return j + 1 >= n or at(g[1], j + 1)
        if op == "F":
            return any(at(g[1], k) for k in range(j, n))
        if op == "G":
            return all(at(g[1], k) for k in range(j, n))
        if op == "&":
            return at(g[1], j) and at(g[2], j)
        if op == "|":
            return at(g[1], j) or at(g[2], j)
        if op == "->":
            return (not at(g[1], j)) or at(g[2], j)
        if op == "<->":
            return at(g[1], j) == at(g[2], j)
        if op == "U":
            return any(at(g[2], k) and all(at(g[1], m) for m in range(j, k)) for k in range(j, n))
        if op == "R":
            return all(at(g[2], k) or any(at(g[1], m) for m in range(j, k)) for k in range(j, n))
        if op == "W":
            return at(("U", g[1], g[2]), j) or at(("G", g[1]), j)
        if op in ("seq", "all", "repeat"):
            return bool(completions(g, j))
        raise ValueError(f"unknown operator {op!r}")

    @cache
    def completions(p: Formula, start: int) -> frozenset[int]:
        if p[0] == "repeat":
            return completions(("seq", (p[2],) * p[1]), start)
        if p[0] == "seq":
            ends = {start - 1}
            for item in p[1]:
                ends = set().union(*(completions(item, e + 1) for e in ends if e + 1 < n))
            return frozenset(ends)
        if p[0] == "all":
            sets = [completions(item, start) for item in p[1]]
            if not all(sets):
                return frozenset()
            # max(e_1..e_n) over all choices: e is one member's completion and
            # every other member has a completion at or before e.
            return frozenset(
                e for s in sets for e in s if all(min(t) <= e for t in sets)
            )
        return frozenset(e for e in range(start, n) if at(p, e))

    return at(f, i)
