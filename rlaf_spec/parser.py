"""The language front end: formula text -> :class:`Formula`, `.ltl` text -> :class:`SpecSource`.

First stage of the pipeline ``text -> Formula -> DFA``. The grammars live in
``grammars/ltlf.lark`` (formulas) and ``grammars/spec.lark`` (the file format,
appended to the formula grammar); both are read at run time and turned into
LALR parsers once. A Transformer builds the AST (and, bottom-up, whether each
node is an event); name resolution and the checks of the file format happen
in :func:`parse_spec`.

Every mistake in the text becomes a :class:`~rlaf_spec.errors.SpecError` with
file, line and column (from 1) and a message that names the mistake (syntax
errors are named by :mod:`rlaf_spec.diagnose`); Lark's own exceptions never
reach the caller. Nothing here recurses on the input, so any depth of nesting
parses; the limits are on size (:data:`MAX_TEXT`, :data:`MAX_REPEAT`).

>>> str(parse("a & b U c"))
'a & b U c'
>>> parse("F a & b") == parse("(F a) & b")
True
>>> parse("seq(a, b")
Traceback (most recent call last):
...
rlaf_spec.errors.SpecSyntaxError: <formula>:1:9: error: missing `)`
  seq(a, b
          ^
hint: the `(` at line 1, column 4 is never closed
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from typing import NamedTuple

from lark import Lark, Token, Transformer_NonRecursive, Tree, v_args
from lark.exceptions import UnexpectedInput, VisitError
from lark.tree import Meta

from rlaf_spec.diagnose import (
    Source,
    did_you_mean,
    keyword_error,
    syntax_error,
)
from rlaf_spec.errors import SpecError, SpecNameError, SpecSyntaxError, SpecValueError
from rlaf_spec.formula import (
    FALSE,
    KEYWORDS,
    LAST,
    TRUE,
    AllOf,
    Always,
    And,
    Atom,
    Eventually,
    Formula,
    Iff,
    Implies,
    Next,
    Not,
    Or,
    Release,
    Repeat,
    Seq,
    Until,
    WeakNext,
    WeakUntil,
    is_pattern,
)

__all__ = ["MAX_REPEAT", "MAX_TEXT", "SpecSource", "grammar_text", "parse", "parse_spec"]

#: Largest count ``repeat(n, p)`` accepts. ``repeat(n, a)`` has a DFA of
#: n + 1 states and its compile time grows faster than n (about 1.4 s at
#: 1,000, 14 s at 4,000 on the reference machine), so the bound is where a
#: compile still takes about a second; no task needs more copies.
MAX_REPEAT = 1_000

#: Longest text (in characters) that :func:`parse` and :func:`parse_spec` take;
#: far above any spec a person writes, it bounds the parser's time and memory
#: (about 3 s for a formula of this size).
MAX_TEXT = 1_000_000


# --------------------------------------------------------------------------
# The parsers


def grammar_text(name: str) -> str:
    """The text of the shipped grammar ``grammars/<name>.lark`` (``"ltlf"`` or ``"spec"``)."""
    # `rlaf_spec/grammars` is the top-level `grammars/` folder (a symlink in
    # the source tree, real files in the wheel): one lookup for every install.
    root: Traversable = resources.files("rlaf_spec.grammars")
    return (root / f"{name}.lark").read_text(encoding="utf-8")


def _lalr(text: str, start: str) -> Lark:
    # The basic (context-free) lexer sees every terminal everywhere, so a
    # keyword is a keyword in every position and `letter` is always a NAME.
    return Lark(text, start=start, parser="lalr", lexer="basic", propagate_positions=True)


@functools.cache
def _formula_parser() -> Lark:
    return _lalr(grammar_text("ltlf"), "start")


@functools.cache
def _spec_parser() -> Lark:
    return _lalr(grammar_text("ltlf") + "\n" + grammar_text("spec"), "spec")


# --------------------------------------------------------------------------
# Public API


@dataclass(frozen=True)
class SpecSource:
    """A parsed `.ltl` file: its declarations and its formula, before compilation."""

    name: str
    """The task name (``task NAME``)."""
    props: tuple[str, ...]
    """The declared propositions, in declaration order."""
    exclusive: tuple[tuple[str, ...], ...]
    """The mutually exclusive groups (``exclusive a, b, ...``), in file order."""
    definitions: tuple[tuple[str, Formula], ...]
    """The ``let`` definitions in file order, each with earlier lets substituted."""
    formula: Formula
    """The task formula, with every ``let`` name replaced by its definition."""
    text: str = field(repr=False)
    """The source text."""
    file: str | None = None
    """Where the text came from, for error messages."""


def parse(text: str, *, file: str | None = None) -> Formula:
    """Parse a bare formula (DESIGN 2.1, 2.2); any lower-case non-keyword atom is allowed.

    Raises :class:`SpecSyntaxError` for text that does not follow the grammar
    and :class:`SpecValueError` for a misused pattern (``repeat(0, a)``,
    ``seq(F a)``) or a text longer than :data:`MAX_TEXT`. Any depth of
    nesting parses: nothing here recurses.

    >>> parse("G !a -> F b") == Implies(Always(Not(Atom("a"))), Eventually(Atom("b")))
    True
    >>> parse("seq(wood, all(iron, stone))") == Seq(
    ...     (Atom("wood"), AllOf((Atom("iron"), Atom("stone")))))
    True
    """
    src = Source(text, file)
    tree = _parse_tree(src, _formula_parser())
    return _build(src, tree, functools.partial(_bare_atom, src)).formula


def parse_spec(text: str, *, file: str | None = None) -> SpecSource:
    """Parse the text of a `.ltl` file (format: docs/spec-language.md).

    Checks what the grammar cannot: exactly one ``task`` and one ``formula``;
    names declared before use, once, and not keywords; ``exclusive`` groups of
    at least two declared propositions. Errors are :class:`SpecError`
    subclasses located in ``text``.

    >>> s = parse_spec("task t\\nprops a, b\\nlet ab = seq(a, b)\\nformula ab & G !b")
    >>> s.name, s.props, str(s.formula)
    ('t', ('a', 'b'), 'seq(a, b) & G !b')
    """
    src = Source(text, file)
    tree = _parse_tree(src, _spec_parser())
    return _SpecReader(src, tree).read()


# --------------------------------------------------------------------------
# Building the AST


class _Node(NamedTuple):
    """A built formula and whether it is propositional (an event), known bottom-up."""

    formula: Formula
    propositional: bool


class _Item(NamedTuple):
    """A pattern item with where it starts and ends in the text."""

    node: _Node
    start: int
    end: int


def _unary(cls: Callable[[Formula], Formula], *, boolean: bool = False
           ) -> Callable[[_Builder, list[_Node]], _Node]:
    def build(self: _Builder, c: list[_Node]) -> _Node:
        return _Node(cls(c[0].formula), boolean and c[0].propositional)
    return build


def _binary(cls: Callable[[Formula, Formula], Formula], *, boolean: bool = False
            ) -> Callable[[_Builder, list[_Node]], _Node]:
    def build(self: _Builder, c: list[_Node]) -> _Node:
        left, right = c
        return _Node(cls(left.formula, right.formula),
                     boolean and left.propositional and right.propositional)
    return build


class _Builder(Transformer_NonRecursive):
    """Parse tree -> :class:`_Node`. Atoms go through ``resolve``, which may substitute or refuse.

    Non-recursive, so that a formula nested 100,000 deep cannot exhaust
    Python's recursion limit; whether a node is propositional is computed
    bottom-up with the node, so that checking pattern items costs nothing.
    """

    def __init__(self, src: Source, resolve: Callable[[Token], _Node]) -> None:
        super().__init__()
        self._src = src
        self._resolve = resolve

    def atom(self, c: list[Token]) -> _Node:
        return self._resolve(c[0])

    def true(self, _: list[object]) -> _Node:
        return _Node(TRUE, True)

    def false(self, _: list[object]) -> _Node:
        return _Node(FALSE, True)

    def last(self, _: list[object]) -> _Node:
        # `last` talks about the position in the trace: not an event.
        return _Node(LAST, False)

    not_ = _unary(Not, boolean=True)
    next = _unary(Next)
    weak_next = _unary(WeakNext)
    eventually = _unary(Eventually)
    always = _unary(Always)
    and_ = _binary(And, boolean=True)
    or_ = _binary(Or, boolean=True)
    implies = _binary(Implies, boolean=True)
    iff = _binary(Iff, boolean=True)
    until = _binary(Until)
    release = _binary(Release)
    weak_until = _binary(WeakUntil)

    @v_args(meta=True)
    def item(self, meta: Meta, c: list[_Node]) -> _Item:
        return _Item(c[0], meta.start_pos, meta.end_pos)

    def seq(self, c: list[_Item]) -> _Node:
        return _Node(Seq(self._items("seq", c)), False)

    def all(self, c: list[_Item]) -> _Node:
        return _Node(AllOf(self._items("all", c)), False)

    def repeat(self, c: list[Token | _Item]) -> _Node:
        count, item = c
        assert isinstance(count, Token) and isinstance(item, _Item)
        # Compare the digits before converting: int() refuses huge literals.
        digits = count.lstrip("0")
        if not digits:
            raise self._src.error(
                SpecValueError, "`repeat` needs a count of at least 1", count.start_pos or 0,
                hint="`repeat(n, p)` is `seq(p, ..., p)` with n >= 1 copies",
            )
        if len(digits) > len(str(MAX_REPEAT)) or int(digits) > MAX_REPEAT:
            shown = digits if len(digits) <= 12 else digits[:9] + "..."
            raise self._src.error(
                SpecValueError, f"`repeat` count {shown} is above the limit of {MAX_REPEAT}",
                count.start_pos or 0,
                hint=f"the count is at most {MAX_REPEAT}: `repeat(n, a)` has a DFA of "
                "n + 1 states",
            )
        (f,) = self._items("repeat", [item])
        return _Node(Repeat(int(digits), f), False)

    def _items(self, pattern: str, items: Sequence[_Item]) -> tuple[Formula, ...]:
        for it in items:
            if not (it.node.propositional or is_pattern(it.node.formula)):
                shown = self._src.text[it.start:it.end]
                if len(shown) > 40:
                    shown = shown[:37] + "..."
                raise self._src.error(
                    SpecValueError,
                    f"`{shown}` cannot be an item of `{pattern}`: "
                    "pattern items are events or nested patterns",
                    it.start,
                    hint="an event is propositional (atoms, `true`, `false`, `!`, `&`, `|`, "
                    "`->`, `<->`); put temporal operators outside: `seq(a, b) & G !c`",
                )
        return tuple(it.node.formula for it in items)


# --------------------------------------------------------------------------
# Source text to tree to AST


def _parse_tree(src: Source, lark: Lark) -> Tree:
    if len(src.text) > MAX_TEXT:
        raise SpecValueError(
            f"the text is {len(src.text):,} characters long; the limit is {MAX_TEXT:,}",
            file=src.file,
            hint="split the task, or name repeated parts with `let`",
        )
    try:
        return lark.parse(src.text)
    except UnexpectedInput as exc:
        raise syntax_error(src, lark, exc) from None


def _build(src: Source, tree: Tree, resolve: Callable[[Token], _Node]) -> _Node:
    try:
        result = _Builder(src, resolve).transform(tree)
    except VisitError as exc:
        if isinstance(exc.orig_exc, SpecError):
            raise exc.orig_exc from None
        raise exc.orig_exc from exc  # a bug of ours: show it, not Lark's wrapper
    assert isinstance(result, _Node)
    return result


def _bare_atom(src: Source, tok: Token) -> _Node:
    """Atom resolution for a bare formula: anything but a keyword."""
    if tok in KEYWORDS:
        raise keyword_error(src, tok)
    return _Node(Atom(str(tok)), True)


# --------------------------------------------------------------------------
# Spec files


class _SpecReader:
    """Walks the statements of a spec tree in file order; names must be declared before use."""

    def __init__(self, src: Source, tree: Tree) -> None:
        self.src = src
        self.statements: list[Tree] = [t for t in tree.children if isinstance(t, Tree)]
        self.props: dict[str, int] = {}  # name -> position of its declaration
        self.lets: dict[str, tuple[_Node, int]] = {}
        self.defining: Token | None = None  # the `let` whose body is being read
        self.exclusive: list[tuple[str, ...]] = []
        # Every name declared anywhere (and by which statement), for "declared later" hints.
        self.declared_anywhere: dict[str, tuple[int, str]] = {}
        for st in self.statements:
            if st.data in ("props", "let"):
                for tok in _names(st)[: None if st.data == "props" else 1]:
                    self.declared_anywhere.setdefault(str(tok), (tok.start_pos or 0, st.data))

    def read(self) -> SpecSource:
        name: Token | None = None
        formula: tuple[Formula, int] | None = None
        for st in self.statements:
            keyword = st.children[0]
            assert isinstance(keyword, Token)
            at = keyword.start_pos or 0
            if st.data == "task":
                if name is not None:
                    raise self._duplicate("task", at, name.start_pos or 0)
                name = _names(st)[0]
            elif st.data == "props":
                for tok in _names(st):
                    self._declare_prop(tok)
            elif st.data == "exclusive":
                self._exclusive(at, _names(st))
            elif st.data == "let":
                self._let(_names(st)[0], st.children[-1])
            else:
                if formula is not None:
                    raise self._duplicate("formula", at, formula[1])
                body = st.children[-1]
                assert isinstance(body, Tree)
                formula = (_build(self.src, body, self._resolve).formula, at)
        if not self.statements:
            raise self.src.error(
                SpecSyntaxError, "the spec is empty" if not self.src.text.strip()
                else "the spec has only comments", 0,
                hint="a spec has a `task NAME`, `props p1, p2, ...` and a `formula ...`; "
                "see docs/spec-language.md",
            )
        if name is None:
            raise self.src.error(
                SpecSyntaxError, "missing `task` statement", 0,
                hint="name the task on the first line, e.g. `task dungeon_quest`",
            )
        if formula is None:
            raise self.src.error(
                SpecSyntaxError, "missing `formula` statement", _end_of_tokens(self.src.text),
                hint="end the file with `formula` and the task's formula",
            )
        return SpecSource(
            name=str(name),
            props=tuple(self.props),
            exclusive=tuple(self.exclusive),
            definitions=tuple((n, node.formula) for n, (node, _) in self.lets.items()),
            formula=formula[0],
            text=self.src.text,
            file=self.src.file,
        )

    def _duplicate(self, keyword: str, at: int, first: int) -> SpecError:
        return self.src.error(
            SpecSyntaxError, f"a spec has one `{keyword}` statement; this is a second one", at,
            hint=f"the first is at {self.src.where(first)}",
        )

    def _declare_prop(self, tok: Token) -> None:
        name, at = str(tok), tok.start_pos or 0
        if name in self.props:
            raise self.src.error(
                SpecNameError, f"proposition `{name}` is declared twice", at,
                hint=f"first declared at {self.src.where(self.props[name])}",
            )
        if name in self.lets:
            raise self.src.error(
                SpecNameError, f"`{name}` is already defined by a `let`", at,
                hint=f"defined at {self.src.where(self.lets[name][1])}; rename one of them",
            )
        self.props[name] = at

    def _exclusive(self, at: int, names: list[Token]) -> None:
        group: list[str] = []
        for tok in names:
            name = str(tok)
            if name not in self.props:
                raise self._undeclared(tok, "in an `exclusive` group", lets=False)
            if name in group:
                raise self.src.error(
                    SpecNameError, f"`{name}` appears twice in this `exclusive` group",
                    tok.start_pos or 0,
                )
            group.append(name)
        if len(group) < 2:
            raise self.src.error(
                SpecValueError, "an `exclusive` group needs at least two propositions", at,
                hint="list the propositions of which at most one holds at a time: "
                "`exclusive a, b, c`",
            )
        self.exclusive.append(tuple(group))

    def _let(self, tok: Token, body: Tree | Token) -> None:
        name, at = str(tok), tok.start_pos or 0
        if name in self.props:
            raise self.src.error(
                SpecNameError, f"`{name}` is a proposition; a `let` needs a new name", at,
                hint=f"declared at {self.src.where(self.props[name])}",
            )
        if name in self.lets:
            raise self.src.error(
                SpecNameError, f"`{name}` is already defined", at,
                hint=f"first defined at {self.src.where(self.lets[name][1])}",
            )
        assert isinstance(body, Tree)
        self.defining = tok
        self.lets[name] = (_build(self.src, body, self._resolve), at)
        self.defining = None

    def _resolve(self, tok: Token) -> _Node:
        name = str(tok)
        if name in self.lets:
            return self.lets[name][0]
        if name in self.props:
            return _Node(Atom(name), True)
        if self.defining is not None and name == str(self.defining):
            raise self.src.error(
                SpecNameError, f"`{name}` is used in its own definition", tok.start_pos or 0,
                hint="a `let` is a name for a formula, not a recursive definition; "
                "for repetition use `G`, `U`, `W` or `repeat(n, p)`",
            )
        raise self._undeclared(tok, "", lets=True)

    def _undeclared(self, tok: Token, context: str, *, lets: bool) -> SpecError:
        name, at = str(tok), tok.start_pos or 0
        known = list(self.props) + (list(self.lets) if lets else [])
        later, by = self.declared_anywhere.get(name, (-1, ""))
        if not lets and name in self.lets:
            hint: str | None = f"`{name}` is a `let` name; groups list propositions"
        elif later > at:
            where = self.src.where(later)
            if by == "let":
                cycle = (" (and a `let` cannot use itself, so definitions are never cyclic)"
                         if self.defining is not None else "")
                return self.src.error(
                    SpecNameError, f"`{name}` is used before its `let`", at,
                    hint=f"`{name}` is defined at {where}; move that `let` above this use"
                    + cycle,
                )
            return self.src.error(
                SpecNameError, f"proposition `{name}` is used before its declaration", at,
                hint=f"`{name}` is declared at {where}; move the `props` line above this use",
            )
        else:
            hint = _capitalised_hint(self.src.text, tok, known) or did_you_mean(name, known)
            if hint is None:
                hint = f"declare it: `props {', '.join([*self.props, name])}`"
        message = f"undeclared proposition `{name}`" + (f" {context}" if context else "")
        return self.src.error(SpecNameError, message, at, hint=hint)


def _names(statement: Tree) -> list[Token]:
    return [c for c in statement.children if isinstance(c, Token) and c.type == "NAME"]


def _capitalised_hint(text: str, tok: Token, known: Sequence[str]) -> str | None:
    """A hint for `Fire` read as `F ire`: operator letters glued to an atom."""
    start = tok.start_pos or 0
    first = start
    while first > 0 and text[first - 1].isupper():
        first -= 1
    word = text[first:start] + str(tok)
    if first < start and word.lower() in known:
        ops = " ".join(text[first:start])
        return (
            f"atoms are lower case: did you mean `{word.lower()}`? "
            f"(`{word}` reads as `{ops} {tok}`)"
        )
    return None


def _end_of_tokens(text: str) -> int:
    """Where the last token of a spec ends (before trailing blanks and comments)."""
    end = 0
    try:
        for tok in _spec_parser().lex(text):
            end = tok.end_pos or end
    except UnexpectedInput:
        pass
    return end
