"""Naming a syntax mistake: Lark's parse failure -> a located :class:`SpecError` with a hint.

Part of the front end (:mod:`rlaf_spec.parser`). When the LALR parser stops,
the tokens before the stop, the token (or character) it stopped at and the
terminals it would have taken say what the writer most likely meant: ``=>``
for ``->``, the word ``until`` for ``U``, a name with a ``-`` in it, a
missing ``)``. The rules go from the most specific reading of the mistake to
the most general, so that the message names the mistake instead of the
parser's state.
"""

from __future__ import annotations

import difflib
import re
import string
import unicodedata
from collections.abc import Sequence
from dataclasses import dataclass

from lark import Lark, Token
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from rlaf_spec.errors import SpecError, SpecSyntaxError
from rlaf_spec.formula import KEYWORDS

__all__ = ["STATEMENT_KEYWORDS", "Source", "did_you_mean", "keyword_error", "syntax_error"]

STATEMENT_KEYWORDS = ("task", "props", "exclusive", "let", "formula")


@dataclass(frozen=True)
class Source:
    """A text being parsed, with where it came from: positions -> line and column."""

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


def keyword_error(src: Source, tok: Token) -> SpecError:
    """``tok`` spells a keyword where a name must stand."""
    return src.error(
        SpecSyntaxError, f"`{tok}` is a keyword", tok.start_pos or 0,
        hint="keywords (" + ", ".join(sorted(KEYWORDS)) + ") cannot name a proposition; "
        f"rename it, e.g. `{tok}_`",
    )


def did_you_mean(name: str, candidates: Sequence[str]) -> str | None:
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
    return f"did you mean `{close[0]}`?" if close else None


# --------------------------------------------------------------------------
# What people write for the operators

_BINARY = frozenset({"<->", "->", "|", "||", "&", "&&", "U", "R", "W"})
_UNARY = frozenset({"!", "~", "X", "WX", "F", "G"})
_PATTERNS = frozenset({"seq", "all", "repeat"})
_CONSTANTS = frozenset({"true", "false", "last"})
# Lark's names for the punctuation terminals, in the order errors list them.
_PUNCTUATION = (("COMMA", ","), ("RPAR", ")"), ("EQUAL", "="))

#: Words used for operators in other tools or in prose: word -> (operator, example).
_WORD_BINARY = {
    "and": "&", "or": "|", "implies": "->", "then": "->", "iff": "<->", "equiv": "<->",
    "until": "U", "release": "R", "releases": "R", "weak_until": "W", "wuntil": "W",
    "xor": "!(a <-> b)",
}
_WORD_UNARY = {
    "not": "!", "next": "X", "weak_next": "WX", "eventually": "F", "finally": "F",
    "always": "G", "globally": "G", "henceforth": "G",
}
# Operator letters written in lower case (`f a`, `a u b`).
_LOWER_UNARY = {"x": "X", "wx": "WX", "f": "F", "g": "G"}
_LOWER_BINARY = {"u": "U", "r": "R", "w": "W"}
#: Names people give the patterns.
_PATTERN_SYNONYMS = {
    "sequence": "seq", "sequential": "seq", "ordered": "seq", "then": "seq",
    "allof": "all", "all_of": "all", "both": "all", "unordered": "all", "each": "all",
    "times": "repeat", "rep": "repeat", "loop": "repeat", "repeated": "repeat",
}
#: Operator spellings of other tools: text -> (our operator, its name).
_OTHER_OPERATORS = {
    "=>": ("->", "implication"), "==>": ("->", "implication"), "-->": ("->", "implication"),
    "-": ("->", "implication"), "--": ("->", "implication"),
    "<=>": ("<->", "equivalence"), "<==>": ("<->", "equivalence"),
    "<-->": ("<->", "equivalence"), "==": ("<->", "equivalence"),
    "===": ("<->", "equivalence"), "=": ("<->", "equivalence"),
    "!=": ("!(a <-> b)", "'a differs from b'"), "^": ("!(a <-> b)", "exclusive or"),
    "&&&": ("&", "conjunction"), "&|": ("&` or `|", "conjunction or disjunction"),
    "|&": ("&` or `|", "conjunction or disjunction"), "|||": ("|", "disjunction"),
    "/\\": ("&", "conjunction"), "\\/": ("|", "disjunction"), "*": ("&", "conjunction"),
    "+": ("|", "disjunction"),
    "∧": ("&", "conjunction"), "∨": ("|", "disjunction"), "¬": ("!", "negation"),
    "→": ("->", "implication"), "⇒": ("->", "implication"), "⊃": ("->", "implication"),
    "↔": ("<->", "equivalence"), "⇔": ("<->", "equivalence"), "≡": ("<->", "equivalence"),
    "□": ("G", "always"), "◇": ("F", "eventually"), "◊": ("F", "eventually"),
    "○": ("X", "next"), "◯": ("X", "next"), "⊤": ("true", "true"), "⊥": ("false", "false"),
}
_OPERATOR_CHARS = frozenset("&|!~<>=-^*+/\\")
_VALID_OPERATORS = frozenset({"&", "&&", "|", "||", "!", "~", "->", "<->"})


def _operator_run(text: str, pos: int) -> str:
    """The run of operator characters starting at ``pos`` (``=>`` in ``a => b``)."""
    end = pos
    while end < len(text) and text[end] in _OPERATOR_CHARS:
        end += 1
    return text[pos:end]


def _not_an_operator(src: Source, run: str, pos: int, *, in_spec: bool) -> SpecError | None:
    """``run`` at ``pos`` looks like an operator of another tool: name ours."""
    if run in _VALID_OPERATORS:
        return None
    if run.startswith(("//", "/*")):
        return src.error(
            SpecSyntaxError, f"`{run[:2]}` does not start a comment", pos,
            hint="comments start with `#` and run to the end of the line" if in_spec else
            "comments (`#`) are allowed in `.ltl` files, not in a bare formula",
        )
    if run.startswith("<-") and run not in _OTHER_OPERATORS or run in ("<=", "<=="):
        return src.error(
            SpecSyntaxError, f"`{run}` is not an operator", pos,
            hint="implication points right: write `b -> a` for 'a if b', or `a <-> b`",
        )
    known = _OTHER_OPERATORS.get(run)
    if known is None and len(run) > 1 and set(run) <= set("&|"):
        known = ("&` or `|", "conjunction or disjunction")
    if known is None:
        return src.error(
            SpecSyntaxError, f"`{run}` is not an operator", pos,
            hint="the operators are `!`, `&`, `|`, `->`, `<->`, `X`, `WX`, `F`, `G`, "
            "`U`, `R`, `W`",
        )
    op, what = known
    hint = f"did you mean `{op}` ({what})?"
    if run == "=" and in_spec:
        hint += " `=` appears only in `let NAME = formula`"
    return src.error(SpecSyntaxError, f"`{run}` is not an operator", pos, hint=hint)


def _word_hint(word: str, op: str, *, unary: bool) -> str:
    if word in _LOWER_UNARY or word in _LOWER_BINARY:
        return f"operators are upper case: did you mean `{op}`?"
    example = f"`{op}a`" if op == "!" else f"`{op} a`" if unary else f"`a {op} b`"
    if op.startswith("!("):
        return f"there is no `{word}`; write `{op}`"
    return f"did you mean `{op}`? e.g. {example}"


# --------------------------------------------------------------------------
# Tokens


def _text(tok: Token) -> str:
    """A token's role: its literal text, or NAME / INT."""
    return tok.type if tok.type in ("NAME", "INT") else str(tok)


def _starts_operand(t: str) -> bool:
    return t in ("NAME", "(") or t in _UNARY or t in _PATTERNS or t in _CONSTANTS


def _ends_operand(t: str) -> bool:
    return t in ("NAME", ")") or t in _CONSTANTS


def _is_word(tok: Token) -> bool:
    return tok.type == "NAME" or str(tok) in KEYWORDS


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


def syntax_error(src: Source, lark: Lark, exc: UnexpectedInput) -> SpecError:
    """The located error for Lark's ``exc`` from parsing ``src`` with ``lark``."""
    in_spec = "TASK" in {t.name for t in lark.terminals}
    if isinstance(exc, UnexpectedCharacters):
        pos = exc.pos_in_stream or 0
        return _bad_character(src, _tokens_before(lark, src.text, pos), pos, in_spec=in_spec)
    if not isinstance(exc, UnexpectedToken):  # pragma: no cover - LALR raises only these two
        return src.error(SpecSyntaxError, "syntax error", exc.pos_in_stream or 0)
    # LALR reports the end of the text as a `$END` token placed on the last token.
    tok = None if exc.token.type == "$END" else exc.token
    pos = len(src.text) if tok is None else (tok.start_pos or 0)
    # Lark's `expected` comes from LALR tables that merge contexts (it offers
    # `)` at the top level); replaying the parser state gives the exact set.
    interactive = exc.interactive_parser
    expected = set(interactive.accepts()) if interactive is not None else set(exc.expected)
    return _bad_token(src, _tokens_before(lark, src.text, pos), tok, expected, in_spec=in_spec)


_STATEMENT_TYPES = frozenset({"TASK", "PROPS", "EXCLUSIVE", "LET", "FORMULA"})


def _statement(before: Sequence[Token]) -> Token | None:
    """The keyword of the statement the tokens ``before`` end in (``None``: a bare formula)."""
    for b in reversed(before):
        if b.type in _STATEMENT_TYPES:
            return b
    return None


def _name_kind(before: Sequence[Token]) -> str:
    """What a name at the end of ``before`` names: "task name", "proposition name", ..."""
    st = _statement(before)
    if st is None:
        return "name"
    if st.type == "TASK":
        return "task name"
    if st.type in ("PROPS", "EXCLUSIVE"):
        return "proposition name"
    if st.type == "LET" and not any(b.type == "EQUAL" for b in before[before.index(st):]):
        return "`let` name"
    return "name"


def _bad_token(
    src: Source, before: list[Token], tok: Token | None, expected: set[str], *, in_spec: bool
) -> SpecError:
    """Name the mistake when ``tok`` (``None``: the end of the text) cannot come next.

    ``before`` are the tokens up to ``tok``; ``expected`` are the terminals
    the parser would have taken instead.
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
    pattern = _text(before[opened[-1] - 1]) if opened and opened[-1] > 0 else ""
    in_pattern = pattern in _PATTERNS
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
    wants_name = "NAME" in expected and not wants_formula

    if prev is not None and tok is not None and prev.type in _STATEMENT_TYPES and t == "=":
        if prev.type == "LET":
            return err(f"expected a `let` name after `let`, found `{tok}`", tok,
                       "write `let NAME = formula`")
        return err(f"no `{tok}` after `{prev}`", tok, f"write `{prev} ...` without the `{tok}`")
    # -- operators of other tools: `=>`, `&&&`, `!=`, `==`
    if tok is not None and not wants_name and tok.type not in ("NAME", "INT", "LPAR", "RPAR"):
        start = tok.start_pos or 0
        if prev is not None and prev.end_pos == start and str(prev)[-1] in _OPERATOR_CHARS:
            start = prev.start_pos or 0  # `&&&` lexes as `&&` `&`: show all three
        if prev is not None and prev.type == "EQUAL" and len(before) >= 3 and \
                before[-3].type == "LET" and t == "=":
            return err("a `let` takes one `=`", prev,
                       "write `let NAME = formula`; equivalence is `<->`")
        if src.text[start:start + 1] in _OPERATOR_CHARS:
            bad = _not_an_operator(src, _operator_run(src.text, start), start, in_spec=in_spec)
            if bad is not None:
                return bad

    # -- a task name of several words: `task my task`
    for i in range(max(0, len(before) - 3), len(before)):
        if before[i].type == "TASK":
            line = src.line_col(before[i].start_pos or 0)[0]
            words = [w for w in [*before[i + 1:], *([tok] if tok is not None else [])]
                     if src.line_col(w.start_pos or 0)[0] == line]
            if len(words) >= 2 and all(_is_word(w) for w in words[:2]) and (
                    str(words[1]) not in STATEMENT_KEYWORDS or words[1] == "task"):
                joined = "_".join(str(w) for w in words[:2])
                return err("a task name is one identifier", words[1],
                           f"join the words with `_`: `task {joined}`")

    if prev is not None and p in _PATTERNS and t != "(":
        usage = "repeat(n, p)" if p == "repeat" else f"{p}(p1, ..., pn)"
        return err(
            f"`{prev}` is a keyword", prev,
            f"write `{usage}`; a proposition cannot be called `{prev}`",
        )
    if prev is not None and p in _CONSTANTS and t == "(":
        return err(f"`{prev}` is a constant, not a function", here,
                   "`last` holds at the final position: `F (a & last)`" if p == "last" else
                   f"write `{prev}` alone")

    # -- numbers
    if tok is not None and t == "INT":
        glued = src.text[tok.end_pos or 0 : (tok.end_pos or 0) + 1]
        if glued and glued in _WORD_CHARS:
            _, word = _word_at(src.text, tok.start_pos or 0)
            return err(f"a name cannot start with a digit: `{word}`", here,
                       f"names start with a letter a-z or `_`: write `_{word}`")
        if "TASK" in expected and not expected & {"LPAR", "AMPERSAND", "COMMA"}:
            return _not_a_statement(src, tok, here)
        if wants_name:
            kind = _name_kind(before)
            return err(
                f"expected a {kind}, found the number `{tok}`", here,
                f"names start with a letter a-z or `_`, e.g. `{'t' if 'task' in kind else 'p'}"
                f"{tok}`",
            )
        return err(
            f"unexpected number `{tok}`", here,
            "numbers appear only as the count of `repeat(n, p)`",
        )

    # -- words for operators: `a until b`, `not a`, `f a`
    in_formula = "AMPERSAND" in expected  # the tokens before end an operand of a formula
    if prev is not None and prev.type == "NAME" and tok is not None and in_formula:
        op = _WORD_UNARY.get(str(prev)) or _LOWER_UNARY.get(str(prev))
        if op is not None and (_starts_operand(t) or t == "("):
            return err(f"`{prev}` is not an operator", prev,
                       _word_hint(str(prev), op, unary=True))
    if tok is not None and tok.type == "NAME" and _ends_operand(p) and in_formula:
        op = _WORD_BINARY.get(str(tok)) or _LOWER_BINARY.get(str(tok))
        if op is not None:
            return err(f"`{tok}` is not an operator", tok, _word_hint(str(tok), op, unary=False))

    # -- calls of unknown functions: `sequence(a, b)`, `eventually(a)`
    if prev is not None and prev.type == "NAME" and t == "(" and in_formula and \
            "\n" not in src.text[prev.end_pos or 0 : tok.start_pos if tok else 0]:
        name = str(prev)
        op = _WORD_UNARY.get(name) or _LOWER_UNARY.get(name)
        if op is not None:
            return err(f"`{name}` is not an operator", prev, _word_hint(name, op, unary=True))
        close = difflib.get_close_matches(name, sorted(_PATTERNS), n=1, cutoff=0.6)
        guess = _PATTERN_SYNONYMS.get(name) or (close[0] if close else None)
        hint = "the patterns are `seq(p1, ..., pn)`, `all(p1, ..., pn)` and `repeat(n, p)`"
        if guess is not None:
            hint = f"did you mean `{guess}(...)`? " + hint
        return err(f"`{name}` is not a pattern: there is no function `{name}(...)`", prev, hint)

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
    if "TASK" in expected and not expected & {"LPAR", "AMPERSAND", "COMMA"}:
        return _not_a_statement(src, tok, here)
    if t in _BINARY and not _ends_operand(p):
        return err(f"`{tok}` needs a left operand", here, f"write a formula before `{tok}`")

    # -- the shape of repeat(n, p)
    if p == "(" and len(before) >= 2 and _text(before[-2]) == "repeat":
        return err(
            "`repeat` needs a count first", here,
            "write `repeat(n, p)`: the count comes first, e.g. `repeat(3, a)`",
        )
    if pattern == "repeat" and (p == "INT" or p == "," and _text(before[-2]) == "INT") and (
            t in (")", "") or p == "INT"):
        count = prev if p == "INT" else before[-2]
        return err("`repeat` needs an item after its count", here,
                   f"write `repeat({count}, p)`, e.g. `repeat({count}, a)`")
    if pattern == "repeat" and t == ",":
        return err("`repeat` takes one item after its count", here,
                   "repeat a sequence of items with `repeat(n, seq(a, b))`")

    if tok is None and opened:
        return err("missing `)`", end, unclosed)
    if wants_formula and not _starts_operand(t):
        if p == "(" and t == ")" and len(before) >= 2 and _text(before[-2]) in ("seq", "all"):
            return err(f"`{before[-2]}` needs at least one item", here,
                       f"write `{before[-2]}(a, b)`")
        after = f" after `{prev}`" if prev is not None else ""
        hint = ("write an LTLf formula, e.g. `F a`" if p != "," else
                "remove the trailing `,`" if t == ")" else "remove the extra `,`")
        return err(f"expected a formula{after}, found {found}", here, hint)
    if wants_name and prev is not None and (tok is None or t not in KEYWORDS):
        lower = (f"names are lower case: `{str(tok).lower()}`"
                 if tok is not None and str(tok).isupper() else None)
        return err(f"expected a {_name_kind(before)} after `{prev}`, found {found}", here, lower)
    if tok is None:
        return err(f"unexpected end of input, expected {_describe_expected(expected)}", end)
    if t == "NAME" and "TASK" in expected and _close_keyword(str(tok)):
        return _not_a_statement(src, tok, here)
    if _ends_operand(p) and _starts_operand(t) and "AMPERSAND" in expected:
        if t == "WX":
            return err("`WX` (weak next) takes one operand", tok, "weak until is `W`: `a W b`")
        hint = "join them with an operator such as `&`, `|`, `->` or `U`"
        if in_pattern:
            hint += ", or separate pattern items with `,`"
        if tok is not None and _starts_prose_line(src, tok.start_pos or 0):
            hint += "; if this line is a comment, start it with `#`"
        return err(f"missing operator before `{tok}`", tok, hint)
    if p == "NAME" and t == "NAME" and "COMMA" in expected:  # a list of names
        return err(f"missing `,` before `{tok}`", tok)
    if "NAME" in expected and (t in KEYWORDS or t in STATEMENT_KEYWORDS):
        if t in STATEMENT_KEYWORDS and p in (",", *STATEMENT_KEYWORDS):
            return err(f"expected a {_name_kind(before)} after `{prev}`, found `{tok}`", tok)
        return keyword_error(src, tok)
    if opened and "RPAR" in expected:
        return err("missing `)`", tok, unclosed)
    # -- inside a list of names (`props`, `exclusive`) or a `let` before its `=`
    if tok is not None and prev is not None and prev.type == "NAME" and (
            expected == {"EQUAL"} or "COMMA" in expected and "AMPERSAND" not in expected):
        kind = "`let` name" if expected == {"EQUAL"} else "proposition name"
        nxt = src.text[tok.end_pos or 0 : (tok.end_pos or 0) + 1]
        if prev.end_pos == tok.start_pos and (str(tok).isupper() or nxt and _is_name_char(nxt)):
            stop = tok.end_pos or 0
            while stop < len(src.text) and _is_name_char(src.text[stop]):
                stop += 1
            word = src.text[prev.start_pos or 0 : stop]
            return err(f"`{tok}` cannot appear in a {kind}", tok,
                       f"{kind}s are identifiers (a-z, 0-9 and `_`): write `{_ascii_name(word)}`")
        line_start = src.text.rfind("\n", 0, tok.start_pos or 0) + 1
        if "COMMA" in expected and not src.text[line_start : tok.start_pos or 0].strip():
            return _not_a_statement(src, tok, tok)  # a new line: most likely a lost `#`
        if expected == {"EQUAL"}:
            return err(f"expected `=` after `let {prev}`, found {found}", tok,
                       "write `let NAME = formula`; a `let` name is one identifier")
        return err(f"unexpected {found} in a list of names", tok,
                   "separate the names with `,`; a statement starts with a keyword")
    last_hint: str | None = None
    if t == "," and not opened:
        last_hint = "`,` separates pattern items and declared names; join formulas with `&`"
    return err(f"unexpected {found}, expected {_describe_expected(expected)}", tok, last_hint)


def _close_keyword(word: str) -> str | None:
    close = difflib.get_close_matches(word, STATEMENT_KEYWORDS, n=1, cutoff=0.6)
    return close[0] if close else None


def _starts_prose_line(src: Source, pos: int) -> bool:
    """``pos`` starts a line of three or more words: a comment that lost its ``#``?"""
    line_start = src.text.rfind("\n", 0, pos) + 1
    line_end = src.text.find("\n", pos)
    line = src.text[line_start : line_end if line_end != -1 else len(src.text)]
    return not src.text[line_start:pos].strip() and len(line.split()) >= 3


def _not_a_statement(src: Source, tok: Token | None, at: Token | int) -> SpecError:
    found = f"`{tok}`" if tok is not None else "end of input"
    close = _close_keyword(str(tok)) if tok is not None and tok.type == "NAME" else None
    pos = at if isinstance(at, int) else (at.start_pos or 0)
    hint = "statements start with `task`, `props`, `exclusive`, `let` or `formula`"
    if _starts_prose_line(src, pos):
        hint += "; if this line is a comment, start it with `#`"
    return src.error(SpecSyntaxError, f"expected a statement, found {found}", pos,
                     hint=f"did you mean `{close}`?" if close else hint)


# --------------------------------------------------------------------------
# Characters the lexer cannot take

_WORD_CHARS = frozenset(string.ascii_letters + string.digits + "_")
_REPEAT_COUNT = re.compile(r"repeat\s*\(\s*[0-9]*\s*\Z")


def _is_name_char(c: str) -> bool:
    """Letters, digits, `_` and what a writer may put in a name (`é`, a combining accent)."""
    return c in _WORD_CHARS or (
        not c.isascii() and (c.isalnum() or unicodedata.combining(c) != 0))


def _word_at(text: str, pos: int) -> tuple[int, str]:
    """The name-like word around ``pos``, with `-` inside it: (start, word)."""
    start = pos
    while start > 0 and (_is_name_char(text[start - 1]) or (
            text[start - 1] == "-" and start >= 2 and _is_name_char(text[start - 2]))):
        start -= 1
    stop = pos
    while stop < len(text) and (_is_name_char(text[stop]) or (
            text[stop] == "-" and stop + 1 < len(text) and _is_name_char(text[stop + 1]))):
        stop += 1
    return start, text[start:stop]


def _ascii_name(word: str) -> str:
    """A legal name close to ``word``: `café-au-lait` -> `cafe_au_lait`."""
    plain = unicodedata.normalize("NFKD", word).encode("ascii", "ignore").decode()
    plain = re.sub(r"[^a-z0-9_]", "_", plain.lower())
    return plain if plain and not plain[0].isdigit() else "_" + plain


def _bad_character(
    src: Source, before: Sequence[Token], pos: int, *, in_spec: bool
) -> SpecError:
    text = src.text
    c = text[pos] if pos < len(text) else ""
    nxt = text[pos + 1 : pos + 2]
    prev_c = text[pos - 1 : pos]

    def err(message: str, at: int = pos, hint: str | None = None) -> SpecError:
        return src.error(SpecSyntaxError, message, at, hint=hint)

    # -- names with a `-` in them: `task my-task`
    if c == "-" and nxt != ">" and _is_name_char(prev_c) and _is_name_char(nxt):
        start, word = _word_at(text, pos)
        kind = _name_kind(before)
        hint = f"{kind}s are identifiers (a-z, 0-9 and `_`): write `{_ascii_name(word)}`"
        if kind == "name":
            hint += "; implication is `->`"
        return err(f"`-` cannot appear in a {kind}", hint=hint)
    # -- a count of repeat that is not a positive integer: `repeat(-1, a)`, `repeat(1.5, a)`
    if not c.isalpha() and _REPEAT_COUNT.search(text, 0, pos):
        return err(f"unexpected character `{c}` in the count of `repeat`",
                   hint="the count is a whole number of at least 1: `repeat(3, a)`")
    # -- operators of other tools: `=>`, `<=>`, `∧`
    if c in _OPERATOR_CHARS:
        start = pos
        while start > 0 and text[start - 1] in _OPERATOR_CHARS:
            start -= 1  # `->>` lexes `->`, then stops at `>`: show all three
        bad = _not_an_operator(src, _operator_run(text, start), start, in_spec=in_spec)
        if bad is not None:
            return bad
    if c in _OTHER_OPERATORS:
        bad = _not_an_operator(src, c, pos, in_spec=in_spec)
        assert bad is not None
        return bad
    # -- upper-case words: `Wood`, `AND`, `True`, `Until`
    if c.isascii() and c.isupper():
        start, word = _word_at(text, pos)
        lower = word.lower()
        op = _WORD_BINARY.get(lower) or _WORD_UNARY.get(lower)
        if op is not None:
            return err(f"`{word}` is not an operator", start,
                       _word_hint(lower, op, unary=lower in _WORD_UNARY))
        if lower in _CONSTANTS:
            return err(f"unexpected character `{c}`",
                       hint=f"constants are lower case: write `{lower}`")
        if lower in KEYWORDS:
            return err(f"unexpected character `{c}`",
                       hint=f"keywords are lower case: write `{lower}`")
        kind = _name_kind(before)
        what = "atoms" if kind == "name" else f"{kind}s"
        return err(f"unexpected character `{c}`",
                   hint=f"{what} are lower case: write `{_ascii_name(word)}`")
    # -- letters outside a-z: `café`
    if not c.isascii() and (c.isalpha() or unicodedata.combining(c)):
        start, word = _word_at(text, pos)
        return err(f"non-ASCII letter `{c}` in a name",
                   hint=f"names use only a-z, 0-9 and `_`: write `{_ascii_name(word)}`")
    if c == "\ufeff":
        where = "at the start of the text" if pos == 0 else "inside the text"
        return err(f"byte-order mark (U+FEFF) {where}",
                   hint="save the file as UTF-8 without a byte-order mark")
    if c and unicodedata.category(c) in ("Zs", "Zl", "Zp", "Cf"):
        name = unicodedata.name(c, "invisible character")
        return err(f"invisible character U+{ord(c):04X} ({name.lower()})",
                   hint="replace it with a plain space, or delete it")
    if c and not c.isprintable():
        why: str | None = None
        if c == "\x00":
            why = "the text has a byte that is not text; is it a binary file?"
        elif c in "\x0b\x0c\x85":
            why = "white space is spaces, tabs and line breaks; replace it with one of them"
        return err(f"unexpected control character U+{ord(c):04X}", hint=why)
    if c == "#":
        return err("unexpected character `#`",
                   hint="comments (`#`) are allowed in `.ltl` files, not in a bare formula")
    if c == ":":
        if nxt == "=":
            return err("`:=` is not how a name is defined", hint="write `let NAME = formula`")
        st = _statement(before)
        if st is not None and before and before[-1] is st:
            return err(f"no `:` after `{st}`", hint=f"write `{st} ...` without the `:`")
    if c in ("\"", "'", "`", "“", "”", "‘", "’"):
        return err(f"unexpected character `{c}`",
                   hint="names are written without quotes")
    if c in ("[", "]", "{", "}"):
        return err(f"unexpected character `{c}`", hint="group with `(` and `)`")
    if c == ";":
        return err("unexpected character `;`",
                   hint="statements need no `;`: each starts with its keyword")
    if c.isalpha():  # pragma: no cover - every letter is handled above
        return err(f"unexpected character `{c}`")
    return err(f"unexpected character `{c}`" if c.isprintable() else
               f"unexpected character U+{ord(c or ' '):04X}")
