"""The language front end: formula text -> :class:`Formula`, `.ltl` text -> :class:`SpecSource`.

First stage of the pipeline ``text -> Formula -> DFA``. The grammars live in
``grammars/ltlf.lark`` (formulas) and ``grammars/spec.lark`` (the file format,
appended to the formula grammar); both are read at run time and turned into
LALR parsers once. A Transformer builds the AST and does nothing else; name
resolution and the checks of the file format happen in :func:`parse_spec`.

Every mistake in the text becomes a :class:`~rlaf_spec.errors.SpecError` with
file, line and column (from 1) and a message that names the mistake; Lark's
own exceptions never reach the caller.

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

import difflib
import functools
import string
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from typing import NamedTuple

from lark import Lark, Token, Transformer_NonRecursive, Tree, v_args
from lark.exceptions import (
    UnexpectedCharacters,
    UnexpectedInput,
    UnexpectedToken,
    VisitError,
)
from lark.tree import Meta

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
    is_propositional,
)

__all__ = ["MAX_REPEAT", "SpecSource", "grammar_text", "parse", "parse_spec"]

#: Largest count ``repeat(n, p)`` accepts; more copies than the compiler's
#: default state limit can never compile.
MAX_REPEAT = 100_000

STATEMENT_KEYWORDS = ("task", "props", "exclusive", "let", "formula")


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
    ``seq(F a)``).

    >>> parse("G !a -> F b")
    Implies(left=Always(arg=Not(arg=Atom(name='a'))), right=Eventually(arg=Atom(name='b')))
    >>> parse("seq(wood, all(iron, stone))") == Seq(
    ...     (Atom("wood"), AllOf((Atom("iron"), Atom("stone")))))
    True
    """
    src = _Source(text, file)
    tree = src.parse_tree(_formula_parser())
    return src.build(tree, src.bare_atom)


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
    src = _Source(text, file)
    tree = src.parse_tree(_spec_parser())
    return _SpecReader(src, tree).read()


# --------------------------------------------------------------------------
# Building the AST


class _Item(NamedTuple):
    """A pattern item with where it starts and ends in the text."""

    formula: Formula
    start: int
    end: int


class _Builder(Transformer_NonRecursive):
    """Parse tree -> Formula. Atoms go through ``resolve``, which may substitute or refuse them.

    Non-recursive, so that a long chain such as ``a & a & ... & a`` cannot
    exhaust Python's recursion limit.
    """

    def __init__(self, src: _Source, resolve: Callable[[Token], Formula]) -> None:
        super().__init__()
        self._src = src
        self._resolve = resolve

    def atom(self, c: list[Token]) -> Formula:
        return self._resolve(c[0])

    def true(self, _: list[object]) -> Formula:
        return TRUE

    def false(self, _: list[object]) -> Formula:
        return FALSE

    def last(self, _: list[object]) -> Formula:
        return LAST

    def not_(self, c: list[Formula]) -> Formula:
        return Not(c[0])

    def next(self, c: list[Formula]) -> Formula:
        return Next(c[0])

    def weak_next(self, c: list[Formula]) -> Formula:
        return WeakNext(c[0])

    def eventually(self, c: list[Formula]) -> Formula:
        return Eventually(c[0])

    def always(self, c: list[Formula]) -> Formula:
        return Always(c[0])

    def and_(self, c: list[Formula]) -> Formula:
        return And(c[0], c[1])

    def or_(self, c: list[Formula]) -> Formula:
        return Or(c[0], c[1])

    def implies(self, c: list[Formula]) -> Formula:
        return Implies(c[0], c[1])

    def iff(self, c: list[Formula]) -> Formula:
        return Iff(c[0], c[1])

    def until(self, c: list[Formula]) -> Formula:
        return Until(c[0], c[1])

    def release(self, c: list[Formula]) -> Formula:
        return Release(c[0], c[1])

    def weak_until(self, c: list[Formula]) -> Formula:
        return WeakUntil(c[0], c[1])

    @v_args(meta=True)
    def item(self, meta: Meta, c: list[Formula]) -> _Item:
        return _Item(c[0], meta.start_pos, meta.end_pos)

    def seq(self, c: list[_Item]) -> Formula:
        return Seq(self._items("seq", c))

    def all(self, c: list[_Item]) -> Formula:
        return AllOf(self._items("all", c))

    def repeat(self, c: list[Token | _Item]) -> Formula:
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
            raise self._src.error(
                SpecValueError, "`repeat` count is too large", count.start_pos or 0,
                hint=f"the count is at most {MAX_REPEAT}",
            )
        (f,) = self._items("repeat", [item])
        return Repeat(int(digits), f)

    def _items(self, pattern: str, items: Sequence[_Item]) -> tuple[Formula, ...]:
        for it in items:
            if not (is_propositional(it.formula) or is_pattern(it.formula)):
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
        return tuple(it.formula for it in items)


# --------------------------------------------------------------------------
# Source text, positions and errors


@dataclass(frozen=True)
class _Source:
    text: str
    file: str | None

    def line_col(self, pos: int) -> tuple[int, int]:
        pos = max(0, min(pos, len(self.text)))
        line = self.text.count("\n", 0, pos) + 1
        return line, pos - (self.text.rfind("\n", 0, pos) + 1) + 1

    def error(
        self, cls: type[SpecError], message: str, pos: int, *, hint: str | None = None
    ) -> SpecError:
        line, col = self.line_col(pos)
        return cls(message, file=self.file, line=line, column=col, source=self.text, hint=hint)

    def where(self, pos: int) -> str:
        line, col = self.line_col(pos)
        return f"line {line}, column {col}"

    def parse_tree(self, lark: Lark) -> Tree:
        try:
            return lark.parse(self.text)
        except UnexpectedInput as exc:
            raise _syntax_error(self, lark, exc) from None

    def build(self, tree: Tree, resolve: Callable[[Token], Formula]) -> Formula:
        try:
            result = _Builder(self, resolve).transform(tree)
        except VisitError as exc:
            if isinstance(exc.orig_exc, SpecError):
                raise exc.orig_exc from None
            if isinstance(exc.orig_exc, RecursionError):
                # The builder is iterative, but the AST helpers it calls recurse.
                raise self.error(
                    SpecValueError, "formula is nested too deeply",
                    getattr(tree.meta, "start_pos", 0),
                    hint="split it into `let` definitions or simplify it",
                ) from None
            raise
        assert isinstance(result, Formula)
        return result

    def bare_atom(self, tok: Token) -> Formula:
        """Atom resolution for a bare formula: anything but a keyword."""
        if tok in KEYWORDS:
            raise _keyword_error(self, tok)
        return Atom(str(tok))


def _keyword_error(src: _Source, tok: Token) -> SpecError:
    return src.error(
        SpecSyntaxError, f"`{tok}` is a keyword", tok.start_pos or 0,
        hint="keywords (" + ", ".join(sorted(KEYWORDS)) + ") cannot name a proposition; "
        f"rename it, e.g. `{tok}_`",
    )


def _did_you_mean(name: str, candidates: Sequence[str]) -> str | None:
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
    return f"did you mean `{close[0]}`?" if close else None


# --------------------------------------------------------------------------
# Spec files


class _SpecReader:
    """Walks the statements of a spec tree in file order; names must be declared before use."""

    def __init__(self, src: _Source, tree: Tree) -> None:
        self.src = src
        self.statements: list[Tree] = [t for t in tree.children if isinstance(t, Tree)]
        self.props: dict[str, int] = {}  # name -> position of its declaration
        self.lets: dict[str, tuple[Formula, int]] = {}
        self.exclusive: list[tuple[str, ...]] = []
        # Every name declared anywhere, for "declared later" hints.
        self.declared_anywhere: dict[str, int] = {}
        for st in self.statements:
            if st.data in ("props", "let"):
                for tok in _names(st)[: None if st.data == "props" else 1]:
                    self.declared_anywhere.setdefault(str(tok), tok.start_pos or 0)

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
                formula = (self.src.build(st.children[-1], self._resolve), at)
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
            definitions=tuple((n, f) for n, (f, _) in self.lets.items()),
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
        self.lets[name] = (self.src.build(body, self._resolve), at)

    def _resolve(self, tok: Token) -> Formula:
        name = str(tok)
        if name in self.lets:
            return self.lets[name][0]
        if name in self.props:
            return Atom(name)
        raise self._undeclared(tok, "", lets=True)

    def _undeclared(self, tok: Token, context: str, *, lets: bool) -> SpecError:
        name, at = str(tok), tok.start_pos or 0
        known = list(self.props) + (list(self.lets) if lets else [])
        later = self.declared_anywhere.get(name)
        if not lets and name in self.lets:
            hint: str | None = f"`{name}` is a `let` name; groups list propositions"
        elif later is not None and later > at:
            hint = (
                f"`{name}` is declared at {self.src.where(later)}, after its use; "
                "declare names before using them"
            )
        else:
            hint = _capitalised_hint(self.src.text, tok, known) or _did_you_mean(name, known)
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


# --------------------------------------------------------------------------
# Syntax errors: name the mistake from the tokens around it

_BINARY = frozenset({"<->", "->", "|", "||", "&", "&&", "U", "R", "W"})
_UNARY = frozenset({"!", "~", "X", "WX", "F", "G"})
_PATTERNS = frozenset({"seq", "all", "repeat"})
_CONSTANTS = frozenset({"true", "false", "last"})
# Lark's names for the punctuation terminals, in the order errors list them.
_PUNCTUATION = (("COMMA", ","), ("RPAR", ")"), ("EQUAL", "="))


def _text(tok: Token) -> str:
    """A token's role: its literal text, or NAME / INT."""
    return tok.type if tok.type in ("NAME", "INT") else str(tok)


def _starts_operand(t: str) -> bool:
    return t in ("NAME", "(") or t in _UNARY or t in _PATTERNS or t in _CONSTANTS


def _ends_operand(t: str) -> bool:
    return t in ("NAME", ")") or t in _CONSTANTS


def _describe_expected(expected: set[str]) -> str:
    """Lark's expected terminals in words: "`)`, `,` or an operator"."""
    parts: list[str] = []
    if "LPAR" in expected:  # wherever a formula may start, so may `(`
        parts.append("a formula")
    elif "NAME" in expected:
        parts.append("a name")
    if expected & {"AMPERSAND", "VBAR", "_UNTIL"}:
        parts.append("an operator")
    parts += [f"`{text}`" for name, text in _PUNCTUATION if name in expected]
    if "INT" in expected:
        parts.append("a number")
    if "TASK" in expected:
        parts.append("a statement")
    if "$END" in expected:
        parts.append("end of input")
    if not parts:
        return "something else"
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " or " + parts[-1]


def _tokens_before(lark: Lark, text: str, pos: int) -> list[Token]:
    out: list[Token] = []
    try:
        for tok in lark.lex(text):
            if (tok.start_pos or 0) >= pos:
                break
            out.append(tok)
    except UnexpectedInput:
        pass
    return out


def _syntax_error(src: _Source, lark: Lark, exc: UnexpectedInput) -> SpecError:
    if isinstance(exc, UnexpectedCharacters):
        return _bad_character(src, exc.pos_in_stream or 0)
    if not isinstance(exc, UnexpectedToken):  # pragma: no cover - LALR raises only these two
        return src.error(SpecSyntaxError, "syntax error", exc.pos_in_stream or 0)
    # LALR reports the end of the text as a `$END` token placed on the last token.
    tok = None if exc.token.type == "$END" else exc.token
    pos = len(src.text) if tok is None else (tok.start_pos or 0)
    # Lark's `expected` comes from LALR tables that merge contexts (it offers
    # `)` at the top level); replaying the parser state gives the exact set.
    interactive = exc.interactive_parser
    expected = set(interactive.accepts()) if interactive is not None else set(exc.expected)
    return _bad_token(src, _tokens_before(lark, src.text, pos), tok, expected)


def _bad_token(
    src: _Source, before: list[Token], tok: Token | None, expected: set[str]
) -> SpecError:
    """Name the mistake when ``tok`` (``None``: the end of the text) cannot come next.

    ``before`` are the tokens up to ``tok``; ``expected`` are the terminals
    the parser would have taken instead. The rules go from the most specific
    reading of the mistake to the most general.
    """

    def err(message: str, at: Token | int, hint: str | None = None) -> SpecError:
        pos = at if isinstance(at, int) else (at.start_pos or 0)
        return src.error(SpecSyntaxError, message, pos, hint=hint)

    opened: list[int] = []  # indices in `before` of the `(` not yet closed, innermost last
    for i, b in enumerate(before):
        if b == "(":
            opened.append(i)
        elif b == ")" and opened:
            opened.pop()
    in_pattern = bool(opened) and opened[-1] > 0 and _text(before[opened[-1] - 1]) in _PATTERNS
    prev = before[-1] if before else None
    p = _text(prev) if prev is not None else ""
    t = _text(tok) if tok is not None else ""
    end = (prev.end_pos or 0) if prev is not None else 0
    here: Token | int = tok if tok is not None else end
    found = f"`{tok}`" if tok is not None else "end of input"
    unclosed = (
        f"the `(` at {src.where(before[opened[-1]].start_pos or 0)} is never closed"
        if opened
        else None
    )
    wants_formula = "LPAR" in expected  # wherever a formula may start, so may `(`

    if t == "INT":
        return err(
            f"unexpected number `{tok}`", here,
            "numbers appear only as the count of `repeat(n, p)`",
        )
    if prev is not None and p in _BINARY:
        hint = f"write a formula after `{prev}`, e.g. `a {prev} b`"
        if t in STATEMENT_KEYWORDS:
            hint += f"; `{tok}` starts a new statement"
        return err(f"`{prev}` needs a right operand", prev, hint)
    if prev is not None and p in _UNARY:
        example = f"{prev}a" if p in ("!", "~") else f"{prev} a"
        return err(
            f"`{prev}` needs an operand", prev, f"write a formula after it, e.g. `{example}`"
        )
    if t == ")" and not opened:
        return err("unmatched `)`", here, "remove it, or add the `(` it closes")
    if prev is not None and p in _PATTERNS and t != "(":
        usage = "repeat(n, p)" if p == "repeat" else f"{p}(p1, ..., pn)"
        return err(
            f"`{prev}` is a keyword", prev,
            f"write `{usage}`; a proposition cannot be called `{prev}`",
        )
    if "TASK" in expected and not expected & {"LPAR", "AMPERSAND", "COMMA"}:
        return _not_a_statement(src, tok, here)
    if t in _BINARY and not _ends_operand(p):
        return err(f"`{tok}` needs a left operand", here, f"write a formula before `{tok}`")
    if p == "(" and len(before) >= 2 and _text(before[-2]) == "repeat":
        return err(
            "`repeat` needs a count first", here,
            "write `repeat(n, p)` with n a positive integer",
        )
    if tok is None and opened:
        return err("missing `)`", end, unclosed)
    if wants_formula and not _starts_operand(t):
        if p == "(" and t == ")" and len(before) >= 2 and _text(before[-2]) in ("seq", "all"):
            return err(f"`{before[-2]}` needs at least one item", here)
        after = f" after `{prev}`" if prev is not None else ""
        hint = "remove the trailing `,`" if p == "," else "write an LTLf formula, e.g. `F a`"
        return err(f"expected a formula{after}, found {found}", here, hint)
    if tok is None:
        return err(f"unexpected end of input, expected {_describe_expected(expected)}", end)
    if t == "NAME" and "TASK" in expected and _close_keyword(str(tok)):
        return _not_a_statement(src, tok, here)
    if _ends_operand(p) and _starts_operand(t) and expected & {"AMPERSAND", "COMMA"}:
        if "AMPERSAND" not in expected:  # a list of names, not a formula
            return err(f"missing `,` before `{tok}`", tok)
        if t == "WX":
            return err("`WX` (weak next) takes one operand", tok, "weak until is `W`: `a W b`")
        hint = "join them with an operator such as `&`, `|`, `->` or `U`"
        if in_pattern:
            hint += ", or separate pattern items with `,`"
        return err(f"missing operator before `{tok}`", tok, hint)
    if "NAME" in expected and (t in KEYWORDS or t in STATEMENT_KEYWORDS):
        if t in STATEMENT_KEYWORDS and p in (",", *STATEMENT_KEYWORDS):
            return err(f"expected a name after `{prev}`, found `{tok}`", tok)
        return _keyword_error(src, tok)
    if opened and "RPAR" in expected:
        return err("missing `)`", tok, unclosed)
    return err(
        f"unexpected {found}, expected {_describe_expected(expected)}", tok,
        "equivalence is `<->`" if t == "=" else None,
    )


def _close_keyword(word: str) -> str | None:
    close = difflib.get_close_matches(word, STATEMENT_KEYWORDS, n=1, cutoff=0.6)
    return close[0] if close else None


def _not_a_statement(src: _Source, tok: Token | None, at: Token | int) -> SpecError:
    found = f"`{tok}`" if tok is not None else "end of input"
    close = _close_keyword(str(tok)) if tok is not None and tok.type == "NAME" else None
    return src.error(
        SpecSyntaxError, f"expected a statement, found {found}",
        at if isinstance(at, int) else (at.start_pos or 0),
        hint=f"did you mean `{close}`?" if close else
        "statements start with `task`, `props`, `exclusive`, `let` or `formula`",
    )


_WORD_CHARS = string.ascii_letters + string.digits + "_"


def _bad_character(src: _Source, pos: int) -> SpecError:
    text = src.text
    c = text[pos] if pos < len(text) else ""
    shown = f"`{c}`" if c.isprintable() and not c.isspace() else f"U+{ord(c or ' '):04X}"
    nxt = text[pos + 1 : pos + 2]
    hint: str | None = None
    if c.isascii() and c.isupper():
        head, tail = text[:pos], text[pos:]
        start, stop = len(head.rstrip(_WORD_CHARS)), len(tail) - len(tail.lstrip(_WORD_CHARS))
        word = head[start:] + tail[:stop]
        hint = f"atoms are lower case: write `{word.lower()}`"
    elif c == "#":
        hint = "comments (`#`) are allowed in `.ltl` files, not in a bare formula"
    elif c == "-" or (c == "=" and nxt == ">"):
        hint = "implication is `->`"
    elif c in ("<", "="):
        hint = "equivalence is `<->`" + ("; `=` appears only in `let NAME = formula`"
                                          if c == "=" else "")
    elif c in ("\"", "'"):
        hint = "atoms are written without quotes"
    elif c in ("[", "]", "{", "}"):
        hint = "group with `(` and `)`"
    elif c == ";":
        hint = "statements need no `;`: each starts with its keyword"
    elif c.isalpha():
        hint = "atoms use the letters a-z, the digits 0-9 and `_`"
    return src.error(SpecSyntaxError, f"unexpected character {shown}", pos, hint=hint)
