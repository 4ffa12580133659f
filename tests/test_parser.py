"""rlaf_spec.parser: precedence, lexing, sugar, the `.ltl` format, located errors, round trip."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from strategies import formulas, propositional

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
)
from rlaf_spec.parser import MAX_REPEAT, MAX_TEXT, SpecSource, parse, parse_spec

SPECS = Path(__file__).resolve().parent.parent / "specs"
a, b, c, d = Atom("a"), Atom("b"), Atom("c"), Atom("d")


# --------------------------------------------------------------------------
# Formulas


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # DESIGN 2.1's examples
        ("a & b U c", And(a, Until(b, c))),
        ("F a & b", And(Eventually(a), b)),
        # the ladder, loosest first: <->, ->, |, &, U/R/W, unary
        ("a <-> b -> c", Iff(a, Implies(b, c))),
        ("a -> b | c", Implies(a, Or(b, c))),
        ("a | b & c", Or(a, And(b, c))),
        ("a & b R c", And(a, Release(b, c))),
        ("!a U b", Until(Not(a), b)),
        ("X a W b", WeakUntil(Next(a), b)),
        ("G a -> F b", Implies(Always(a), Eventually(b))),
        # associativity
        ("a -> b -> c", Implies(a, Implies(b, c))),
        ("a <-> b <-> c", Iff(Iff(a, b), c)),
        ("a | b | c", Or(Or(a, b), c)),
        ("a & b & c", And(And(a, b), c)),
        ("a U b U c", Until(a, Until(b, c))),
        ("a U b R c W d", Until(a, Release(b, WeakUntil(c, d)))),
        # parentheses override
        ("(a -> b) -> c", Implies(Implies(a, b), c)),
        ("(a & b) U c", Until(And(a, b), c)),
        ("F (a & b)", Eventually(And(a, b))),
        # aliases
        ("~a", Not(a)),
        ("a && b", And(a, b)),
        ("a || b", Or(a, b)),
        ("~a && b || c", Or(And(Not(a), b), c)),
        # constants
        ("true & false | last", Or(And(TRUE, FALSE), LAST)),
        ("G (last -> a)", Always(Implies(LAST, a))),
    ],
)
def test_precedence_and_associativity(text: str, expected: object) -> None:
    assert parse(text) == expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("FGa", Eventually(Always(a))),
        ("F G a", Eventually(Always(a))),
        ("GFa", Always(Eventually(a))),
        ("WX a", WeakNext(a)),
        ("WXa", WeakNext(a)),
        ("a W b", WeakUntil(a, b)),
        ("a W X b", WeakUntil(a, Next(b))),
        ("X(a)", Next(a)),
        ("XX a", Next(Next(a))),
        ("G!a", Always(Not(a))),
        ("!!a", Not(Not(a))),
        ("a U(b)", Until(a, b)),
        ("(a)U(b)", Until(a, b)),
        # identifiers that contain or extend keywords are atoms
        ("sequence & allow & trueish & lasting", And(And(And(
            Atom("sequence"), Atom("allow")), Atom("trueish")), Atom("lasting"))),
        ("_x1 | wood_2", Or(Atom("_x1"), Atom("wood_2"))),
        ("  a\n\t&\r\n b  ", And(a, b)),
    ],
)
def test_lexing(text: str, expected: object) -> None:
    assert parse(text) == expected


def test_sugar_is_kept_in_the_ast() -> None:
    assert parse("seq(a, b)") == Seq((a, b))
    assert parse("all(a)") == AllOf((a,))
    assert parse("repeat(3, seq(a, b))") == Repeat(3, Seq((a, b)))
    assert parse("seq(all(seq(a, b), c), d)") == Seq((AllOf((Seq((a, b)), c)), d))
    assert parse("repeat(007, a)") == Repeat(7, a)
    # patterns are formulas and mix with the operators
    assert parse("seq(a, b) & G !c") == And(Seq((a, b)), Always(Not(c)))
    assert parse("!all(a, b)") == Not(AllOf((a, b)))


def test_pattern_items_may_be_any_event() -> None:
    f = parse("seq(a & !b, true, false, a -> b, a <-> (b | c))")
    assert f == Seq((And(a, Not(b)), TRUE, FALSE, Implies(a, b), Iff(a, Or(b, c))))


@pytest.mark.parametrize(
    ("text", "column", "shown"),
    [
        ("seq(a, F b)", 8, "F b"),
        ("all(X a)", 5, "X a"),
        ("repeat(2, a U b)", 11, "a U b"),
        ("seq(a, last)", 8, "last"),
        ("seq(seq(a, G b))", 12, "G b"),
        ("seq(a, !seq(b))", 8, "!seq(b)"),
    ],
)
def test_temporal_pattern_items_are_refused(text: str, column: int, shown: str) -> None:
    with pytest.raises(SpecValueError) as info:
        parse(text)
    e = info.value
    assert (e.line, e.column) == (1, column)
    assert f"`{shown}`" in e.message
    assert "pattern items are events or nested patterns" in e.message


def test_repeat_count_bounds() -> None:
    for text in ("repeat(0, a)", "repeat(000, a)"):
        with pytest.raises(SpecValueError, match="at least 1") as info:
            parse(text)
        assert info.value.column == 8
    assert parse(f"repeat({MAX_REPEAT}, a)") == Repeat(MAX_REPEAT, a)
    for count in (MAX_REPEAT + 1, "9" * 5000):  # the latter is past int()'s digit limit
        with pytest.raises(SpecValueError, match=f"above the limit of {MAX_REPEAT}"):
            parse(f"repeat({count}, a)")


def test_long_chains_do_not_hit_the_recursion_limit() -> None:
    assert isinstance(parse(" & ".join(["a"] * 3000)), And)
    assert isinstance(parse("!" * 3000 + "a"), Not)
    assert parse("(" * 3000 + "a" + ")" * 3000) == a
    # pattern items are checked bottom-up, not by walking each item again
    assert isinstance(parse("seq(" + "!" * 5000 + "a)"), Seq)
    assert isinstance(parse("seq(" * 3000 + "a" + ")" * 3000), Seq)
    with pytest.raises(SpecValueError, match="cannot be an item"):
        parse("seq(" * 3000 + "F a" + ")" * 3000)


DEEP = 100_000


@pytest.mark.parametrize("text", [
    "!" * DEEP + "a",
    "X " * (DEEP // 10) + "a",
    "(" * DEEP + "a" + ")" * DEEP,
    " & ".join(["a"] * DEEP),
    # The right-associative chains take the same path (a deep LALR stack) at a
    # fifth of the length, to keep the suite fast; parsing is linear.
    " U ".join(["a"] * (DEEP // 5)),
    " -> ".join(["a"] * (DEEP // 5)),
], ids=["not", "next", "parens", "and-chain", "until-chain", "implies-chain"])
def test_nested_100000_deep_parses(text: str) -> None:
    f = parse(text)
    depth = 0
    while f.children():  # walk down the leftmost or only branch, without recursion
        f = f.children()[-1] if isinstance(f, (Until, Implies)) else f.children()[0]
        depth += 1
    assert f == a and depth in (0, DEEP // 10, DEEP // 5 - 1, DEEP - 1, DEEP)


def test_deep_errors_are_located() -> None:
    with pytest.raises(SpecSyntaxError, match="missing `\\)`") as info:
        parse("(" * DEEP + "a")
    assert (info.value.line, info.value.column) == (1, DEEP + 2)
    with pytest.raises(SpecSyntaxError, match="`!` needs an operand") as info:
        parse("!" * DEEP)
    assert info.value.column == DEEP


def test_text_size_limit() -> None:
    with pytest.raises(SpecValueError, match="the limit is 1,000,000") as info:
        parse("a" + " " * MAX_TEXT)
    assert info.value.line is None
    with pytest.raises(SpecValueError, match="the limit"):
        parse_spec("#" * (MAX_TEXT + 1))


@given(formulas())
@settings(max_examples=300)
def test_round_trip(f: object) -> None:
    assert parse(str(f)) == f


@given(propositional(("a", "b", "c"), max_depth=5))
def test_round_trip_propositional(f: object) -> None:
    assert parse(str(f)) == f


# --------------------------------------------------------------------------
# Formula errors: (text, class, message, line, column, hint substring)

FORMULA_ERRORS = [
    ("(a & b", SpecSyntaxError, "missing `)`", 1, 7, "the `(` at line 1, column 1"),
    ("seq(a, b", SpecSyntaxError, "missing `)`", 1, 9, "column 4 is never closed"),
    ("(a\n & (b |\n c", SpecSyntaxError, "missing `)`", 3, 3, "line 2, column 4"),
    ("a & b)", SpecSyntaxError, "unmatched `)`", 1, 6, "remove it"),
    (")", SpecSyntaxError, "unmatched `)`", 1, 1, None),
    ("a U", SpecSyntaxError, "`U` needs a right operand", 1, 3, "`a U b`"),
    ("(a U)", SpecSyntaxError, "`U` needs a right operand", 1, 4, None),
    ("a U )", SpecSyntaxError, "`U` needs a right operand", 1, 3, None),
    ("a U & b", SpecSyntaxError, "`U` needs a right operand", 1, 3, None),
    ("a ->", SpecSyntaxError, "`->` needs a right operand", 1, 3, None),
    ("seq(a &, b)", SpecSyntaxError, "`&` needs a right operand", 1, 7, None),
    ("& a", SpecSyntaxError, "`&` needs a left operand", 1, 1, None),
    ("(| a)", SpecSyntaxError, "`|` needs a left operand", 1, 2, None),
    ("!", SpecSyntaxError, "`!` needs an operand", 1, 1, "`!a`"),
    ("a & G", SpecSyntaxError, "`G` needs an operand", 1, 5, "`G a`"),
    ("F & a", SpecSyntaxError, "`F` needs an operand", 1, 1, None),
    ("Wood", SpecSyntaxError, "unexpected character `W`", 1, 1,
     "atoms are lower case: write `wood`"),
    ("a & Key", SpecSyntaxError, "unexpected character `K`", 1, 5,
     "atoms are lower case: write `key`"),
    ("woodPile", SpecSyntaxError, "unexpected character `P`", 1, 5, "write `woodpile`"),
    ("a Until b", SpecSyntaxError, "`Until` is not an operator", 1, 3, "did you mean `U`?"),
    ("a AND b", SpecSyntaxError, "`AND` is not an operator", 1, 3, "did you mean `&`?"),
    ("NOT a", SpecSyntaxError, "`NOT` is not an operator", 1, 1, "did you mean `!`?"),
    ("True", SpecSyntaxError, "unexpected character `T`", 1, 1, "constants are lower case"),
    # words for operators
    ("a until b", SpecSyntaxError, "`until` is not an operator", 1, 3, "`a U b`"),
    ("seq(a, b) and c", SpecSyntaxError, "`and` is not an operator", 1, 11, "`a & b`"),
    ("a or b", SpecSyntaxError, "`or` is not an operator", 1, 3, "`a | b`"),
    ("a implies b", SpecSyntaxError, "`implies` is not an operator", 1, 3, "`a -> b`"),
    ("a iff b", SpecSyntaxError, "`iff` is not an operator", 1, 3, "`a <-> b`"),
    ("a release b", SpecSyntaxError, "`release` is not an operator", 1, 3, "`a R b`"),
    ("a xor b", SpecSyntaxError, "`xor` is not an operator", 1, 3, "`!(a <-> b)`"),
    ("not a", SpecSyntaxError, "`not` is not an operator", 1, 1, "`!a`"),
    ("a & not(b)", SpecSyntaxError, "`not` is not an operator", 1, 5, "`!a`"),
    ("eventually a", SpecSyntaxError, "`eventually` is not an operator", 1, 1, "`F a`"),
    ("always(a)", SpecSyntaxError, "`always` is not an operator", 1, 1, "`G a`"),
    ("next a", SpecSyntaxError, "`next` is not an operator", 1, 1, "`X a`"),
    ("f a", SpecSyntaxError, "`f` is not an operator", 1, 1, "upper case: did you mean `F`?"),
    ("a u b", SpecSyntaxError, "`u` is not an operator", 1, 3, "upper case: did you mean `U`?"),
    # calls of functions that do not exist
    ("sequence(a, b)", SpecSyntaxError,
     "`sequence` is not a pattern: there is no function `sequence(...)`", 1, 1,
     "did you mean `seq(...)`?"),
    ("a & foo(b)", SpecSyntaxError, "`foo` is not a pattern: there is no function `foo(...)`",
     1, 5, "`repeat(n, p)`"),
    ("rpeat(2, a)", SpecSyntaxError, "`rpeat` is not a pattern: there is no function "
     "`rpeat(...)`", 1, 1, "did you mean `repeat(...)`?"),
    ("a & task", SpecSyntaxError, "`task` is a keyword", 1, 5, "cannot name a proposition"),
    ("seq & a", SpecSyntaxError, "`seq` is a keyword", 1, 1, "seq(p1, ..., pn)"),
    ("a | repeat", SpecSyntaxError, "`repeat` is a keyword", 1, 5, "repeat(n, p)"),
    ("", SpecSyntaxError, "expected a formula, found end of input", 1, 1, None),
    ("  \n ", SpecSyntaxError, "expected a formula, found end of input", 1, 1, None),
    ("()", SpecSyntaxError, "expected a formula after `(`, found `)`", 1, 2, None),
    ("seq()", SpecSyntaxError, "`seq` needs at least one item", 1, 5, None),
    ("all()", SpecSyntaxError, "`all` needs at least one item", 1, 5, None),
    ("seq(a,)", SpecSyntaxError, "expected a formula after `,`, found `)`", 1, 7, "trailing"),
    ("repeat(a, b)", SpecSyntaxError, "`repeat` needs a count first", 1, 8, None),
    ("a b", SpecSyntaxError, "missing operator before `b`", 1, 3, "`&`"),
    ("seq(a b)", SpecSyntaxError, "missing operator before `b`", 1, 7, "separate pattern items"),
    ("a WX b", SpecSyntaxError, "`WX` (weak next) takes one operand", 1, 3, "`a W b`"),
    ("a & 3", SpecSyntaxError, "unexpected number `3`", 1, 5, "repeat(n, p)"),
    ("a # note", SpecSyntaxError, "unexpected character `#`", 1, 3, "`.ltl` files"),
    # operators of other tools
    ("G(a => F b)", SpecSyntaxError, "`=>` is not an operator", 1, 5, "did you mean `->`"),
    ("a==>b", SpecSyntaxError, "`==>` is not an operator", 1, 2, "did you mean `->`"),
    ("a --> b", SpecSyntaxError, "`-->` is not an operator", 1, 3, "did you mean `->`"),
    ("a - b", SpecSyntaxError, "`-` is not an operator", 1, 3, "did you mean `->`"),
    ("a = b", SpecSyntaxError, "`=` is not an operator", 1, 3, "did you mean `<->`"),
    ("a == b", SpecSyntaxError, "`==` is not an operator", 1, 3, "did you mean `<->`"),
    ("a <=> b", SpecSyntaxError, "`<=>` is not an operator", 1, 3, "did you mean `<->`"),
    ("a <- b", SpecSyntaxError, "`<-` is not an operator", 1, 3, "`b -> a`"),
    ("a != b", SpecSyntaxError, "`!=` is not an operator", 1, 3, "`!(a <-> b)`"),
    ("a ^ b", SpecSyntaxError, "`^` is not an operator", 1, 3, "exclusive or"),
    ("a &&& b", SpecSyntaxError, "`&&&` is not an operator", 1, 3, "did you mean `&`"),
    ("a ||| b", SpecSyntaxError, "`|||` is not an operator", 1, 3, "did you mean `|`"),
    ("a |& b", SpecSyntaxError, "`|&` is not an operator", 1, 3, None),
    ("a < b", SpecSyntaxError, "`<` is not an operator", 1, 3, "the operators are"),
    ("a ∧ b", SpecSyntaxError, "`∧` is not an operator", 1, 3, "did you mean `&`"),
    ("□ a", SpecSyntaxError, "`□` is not an operator", 1, 1, "did you mean `G`"),
    ("a & & b", SpecSyntaxError, "`&` needs a right operand", 1, 3, None),
    ("my-prop", SpecSyntaxError, "`-` cannot appear in a name", 1, 3, "write `my_prop`"),
    # repeat's shape
    ("repeat(3)", SpecSyntaxError, "`repeat` needs an item after its count", 1, 9,
     "`repeat(3, a)`"),
    ("repeat(3, a, b)", SpecSyntaxError, "`repeat` takes one item after its count", 1, 12,
     "repeat(n, seq(a, b))"),
    ("repeat(-1, a)", SpecSyntaxError, "unexpected character `-` in the count of `repeat`",
     1, 8, "at least 1"),
    ("repeat(1.5, a)", SpecSyntaxError, "unexpected character `.` in the count of `repeat`",
     1, 9, None),
    ("a, b", SpecSyntaxError, "unexpected `,`, expected end of input", 1, 2, "join formulas"),
    ("repeat(2, )", SpecSyntaxError, "`repeat` needs an item after its count", 1, 11,
     "`repeat(2, a)`"),
    ("repeat 3 a", SpecSyntaxError, "`repeat` is a keyword", 1, 1, "repeat(n, p)"),
    ("last(a)", SpecSyntaxError, "`last` is a constant, not a function", 1, 5,
     "F (a & last)"),
    ("a & 1b", SpecSyntaxError, "a name cannot start with a digit: `1b`", 1, 5, "`_1b`"),
    ("a & b // c", SpecSyntaxError, "`//` does not start a comment", 1, 7, "`.ltl` files"),
    ("a ->> b", SpecSyntaxError, "`->>` is not an operator", 1, 3, None),
    ("seq(a,,b)", SpecSyntaxError, "expected a formula after `,`, found `,`", 1, 7, "extra"),
    ("a & \"b\"", SpecSyntaxError, "unexpected character `\"`", 1, 5, "without quotes"),
    ("a & é", SpecSyntaxError, "non-ASCII letter `é` in a name", 1, 5, "a-z"),
    ("a & café", SpecSyntaxError, "non-ASCII letter `é` in a name", 1, 8, "write `cafe`"),
    ("a\x00", SpecSyntaxError, "unexpected control character U+0000", 1, 2, "binary"),
    ("\ufeffa", SpecSyntaxError, "byte-order mark (U+FEFF) at the start of the text", 1, 1,
     "without a byte-order mark"),
    ("a &\u00a0b", SpecSyntaxError, "invisible character U+00A0 (no-break space)", 1, 4,
     "plain space"),
    ("repeat(0, a)", SpecValueError, "`repeat` needs a count of at least 1", 1, 8, None),
]


@pytest.mark.parametrize(("text", "cls", "message", "line", "column", "hint"), FORMULA_ERRORS)
def test_formula_errors(
    text: str, cls: type[SpecError], message: str, line: int, column: int, hint: str | None
) -> None:
    with pytest.raises(SpecError) as info:
        parse(text, file="f.txt")
    e = info.value
    assert type(e) is cls
    assert e.message == message
    assert (e.file, e.line, e.column) == ("f.txt", line, column)
    assert e.source == text
    if hint is not None:
        assert e.hint is not None and hint in e.hint


@pytest.mark.parametrize("word", sorted(KEYWORDS - {"true", "false", "last"}))
def test_keywords_are_not_atoms(word: str) -> None:
    with pytest.raises(SpecSyntaxError, match=f"`{word}` is a keyword"):
        parse(f"a & {word}")


def test_error_format_points_at_the_column() -> None:
    with pytest.raises(SpecSyntaxError) as info:
        parse("G (a & b", file="<cli>")
    assert info.value.format() == (
        "<cli>:1:9: error: missing `)`\n"
        "  G (a & b\n"
        "          ^\n"
        "hint: the `(` at line 1, column 3 is never closed"
    )


def test_binary_operator_before_end_names_the_operator() -> None:
    with pytest.raises(SpecSyntaxError) as info:
        parse("G (a U", file="<cli>")
    # An operator with nothing after it is the nearer mistake than the `(`.
    assert info.value.format() == (
        "<cli>:1:6: error: `U` needs a right operand\n"
        "  G (a U\n"
        "       ^\n"
        "hint: write a formula after `U`, e.g. `a U b`"
    )


# --------------------------------------------------------------------------
# Spec files

EXAMPLE = """\
# Dungeon Quest: key before chest, shield any time, dragon last.
task dungeon_quest
props key, chest, shield, dragon
exclusive key, chest, shield, dragon   # at most one holds at a time (optional, repeatable)
let armed = seq(key, chest)            # named sub-formula, usable below
formula
    seq(all(armed, shield),
        dragon)
"""


def test_spec_example() -> None:
    s = parse_spec(EXAMPLE, file="dq.ltl")
    key, chest, shield, dragon = (Atom(n) for n in ("key", "chest", "shield", "dragon"))
    assert s == SpecSource(
        name="dungeon_quest",
        props=("key", "chest", "shield", "dragon"),
        exclusive=(("key", "chest", "shield", "dragon"),),
        definitions=(("armed", Seq((key, chest))),),
        formula=Seq((AllOf((Seq((key, chest)), shield)), dragon)),
        text=EXAMPLE,
        file="dq.ltl",
    )


def test_spec_statements_accumulate_and_lets_chain() -> None:
    s = parse_spec(
        "task t   # comment after the name\n"
        "props a, b\n"
        "props c\n"
        "exclusive a, b\n"
        "exclusive b, c\n"
        "let ab = seq(a, b)\n"
        "let abc = seq(ab, c)  # uses the earlier let\n"
        "formula abc\n"
        "  & G !(a & c)\n"
        "# trailing comment\n"
    )
    assert s.props == ("a", "b", "c")
    assert s.exclusive == (("a", "b"), ("b", "c"))
    ab = Seq((a, b))
    assert s.definitions == (("ab", ab), ("abc", Seq((ab, c))))
    assert s.formula == And(Seq((ab, c)), Always(Not(And(a, c))))


def test_spec_layout_is_free() -> None:
    one_line = parse_spec("task t props a, b formula a U b")
    spread = parse_spec("task\n  t\nprops\n a,\n b\nformula\n\n a\n U\n b\n")
    assert (one_line.name, one_line.props, one_line.formula) == (
        spread.name, spread.props, spread.formula) == ("t", ("a", "b"), Until(a, b))
    # the formula may come before other statements
    s = parse_spec("task t\nprops a\nformula F a\nprops b\n")
    assert s.props == ("a", "b") and s.formula == Eventually(a)


def test_spec_without_props_may_use_constants() -> None:
    s = parse_spec("task t formula true")
    assert (s.props, s.formula) == ((), TRUE)


H = "task t\nprops wood, iron\n"

SPEC_ERRORS = [
    ("", SpecSyntaxError, "the spec is empty", 1, 1, "`task NAME`"),
    ("# only a comment\n\n", SpecSyntaxError, "the spec has only comments", 1, 1, None),
    ("props a\nformula a", SpecSyntaxError, "missing `task` statement", 1, 1, None),
    ("task t\nprops a  # no formula\n", SpecSyntaxError, "missing `formula` statement", 2, 8,
     "`formula`"),
    ("task a\ntask b\nformula true", SpecSyntaxError,
     "a spec has one `task` statement; this is a second one", 2, 1, "line 1, column 6"),
    (H + "formula wood\nformula iron", SpecSyntaxError,
     "a spec has one `formula` statement; this is a second one", 4, 1, "line 3, column 1"),
    (H + "formula wod", SpecNameError, "undeclared proposition `wod`", 3, 9,
     "did you mean `wood`?"),
    (H + "let x = irn\nformula x", SpecNameError, "undeclared proposition `irn`", 3, 9,
     "did you mean `iron`?"),
    (H + "formula stone", SpecNameError, "undeclared proposition `stone`", 3, 9,
     "props wood, iron, stone"),
    (H + "formula x\nlet x = wood", SpecNameError, "`x` is used before its `let`", 3, 9,
     "defined at line 4, column 5; move that `let` above"),
    (H + "formula x\nprops x", SpecNameError, "proposition `x` is used before its declaration",
     3, 9, "declared at line 4, column 7"),
    (H + "let x = y\nlet y = x\nformula x", SpecNameError, "`y` is used before its `let`",
     3, 9, "never cyclic"),
    (H + "let x = x & wood\nformula x", SpecNameError, "`x` is used in its own definition",
     3, 9, "not a recursive definition"),
    ("task t\nprops factory\nformula Factory", SpecNameError,
     "undeclared proposition `actory`", 3, 10, "atoms are lower case: did you mean `factory`?"),
    (H + "formula Wood", SpecSyntaxError, "unexpected character `W`", 3, 9,
     "atoms are lower case: write `wood`"),
    (H + "props wood\nformula wood", SpecNameError, "proposition `wood` is declared twice", 3, 7,
     "first declared at line 2, column 7"),
    ("task t\nprops a, b, a\nformula a", SpecNameError, "proposition `a` is declared twice",
     2, 13, None),
    (H + "exclusive wood, stone\nformula wood", SpecNameError,
     "undeclared proposition `stone` in an `exclusive` group", 3, 17, None),
    (H + "exclusive wood, irn\nformula wood", SpecNameError,
     "undeclared proposition `irn` in an `exclusive` group", 3, 17, "did you mean `iron`?"),
    (H + "exclusive wood\nformula wood", SpecValueError,
     "an `exclusive` group needs at least two propositions", 3, 1, None),
    (H + "exclusive wood, wood\nformula wood", SpecNameError,
     "`wood` appears twice in this `exclusive` group", 3, 17, None),
    (H + "let w = wood\nexclusive w, iron\nformula w", SpecNameError,
     "undeclared proposition `w` in an `exclusive` group", 4, 11, "`let` name"),
    (H + "let wood = iron\nformula wood", SpecNameError,
     "`wood` is a proposition; a `let` needs a new name", 3, 5, None),
    (H + "let x = wood\nlet x = iron\nformula x", SpecNameError, "`x` is already defined",
     4, 5, "line 3, column 5"),
    (H + "let x = wood\nprops x\nformula x", SpecNameError,
     "`x` is already defined by a `let`", 4, 7, None),
    (H + "formula (wood &\n  iron\nlet y = wood", SpecSyntaxError, "missing `)`", 5, 1,
     "line 3, column 9"),
    (H + "formula wood &\nlet y = wood", SpecSyntaxError, "`&` needs a right operand", 3, 14,
     "`let` starts a new statement"),
    (H + "formula\n", SpecSyntaxError, "expected a formula after `formula`, found end of input",
     3, 8, None),
    (H + "let x =\nformula wood", SpecSyntaxError,
     "expected a formula after `=`, found `formula`", 4, 1, None),
    (H + "let x wood\nformula wood", SpecSyntaxError, "expected `=` after `let x`, found `wood`",
     3, 7, "let NAME = formula"),
    (H + "props pow&er\nformula wood", SpecSyntaxError,
     "`&` cannot appear in a proposition name", 3, 10, "write `pow_er`"),
    (H + "props a, b <-> c\nformula wood", SpecSyntaxError,
     "unexpected `<->` in a list of names", 3, 12, "separate the names with `,`"),
    (H + "(the sword is iron)\nformula wood", SpecSyntaxError,
     "expected a statement, found `(`", 3, 1, "if this line is a comment, start it with `#`"),
    (H + "formula wood\nthen the iron", SpecSyntaxError, "`then` is not an operator", 4, 1,
     None),
    (H + "formula wood\nthe iron is hot", SpecSyntaxError, "missing operator before `the`", 4, 1,
     "if this line is a comment, start it with `#`"),
    (H + "let = wood\nformula wood", SpecSyntaxError,
     "expected a `let` name after `let`, found `=`", 3, 5, "let NAME = formula"),
    (H + "let x == wood\nformula x", SpecSyntaxError, "a `let` takes one `=`", 3, 7,
     "let NAME = formula"),
    (H + "let X = wood\nformula X", SpecSyntaxError,
     "expected a `let` name after `let`, found `X`", 3, 5, "names are lower case: `x`"),
    (H + "formula wood\ntask", SpecSyntaxError,
     "expected a task name after `task`, found end of input", 4, 5, None),
    ("Task t\nformula true", SpecSyntaxError, "unexpected character `T`", 1, 1,
     "keywords are lower case: write `task`"),
    (H + "formula wood // and iron", SpecSyntaxError, "`//` does not start a comment", 3, 14,
     "comments start with `#`"),
    (H + "let x := wood\nformula x", SpecSyntaxError, "`:=` is not how a name is defined",
     3, 7, "let NAME = formula"),
    (H + "formula: wood", SpecSyntaxError, "no `:` after `formula`", 3, 8, None),
    (H + "formula = wood", SpecSyntaxError, "no `=` after `formula`", 3, 9, None),
    ("task: t\nformula true", SpecSyntaxError, "no `:` after `task`", 1, 5, None),
    ("task my-task\nformula true", SpecSyntaxError, "`-` cannot appear in a task name", 1, 8,
     "task names are identifiers (a-z, 0-9 and `_`): write `my_task`"),
    ("task my task\nformula true", SpecSyntaxError, "a task name is one identifier", 1, 9,
     "`task my_task`"),
    ("task dungeon quest\nformula true", SpecSyntaxError, "a task name is one identifier",
     1, 14, "`task dungeon_quest`"),
    ("task 3\nformula true", SpecSyntaxError, "expected a task name, found the number `3`",
     1, 6, "`t3`"),
    ("task \"t\"\nformula true", SpecSyntaxError, "unexpected character `\"`", 1, 6,
     "without quotes"),
    ("task Quest\nformula true", SpecSyntaxError, "unexpected character `Q`", 1, 6,
     "task names are lower case: write `quest`"),
    (H + "props my-prop\nformula wood", SpecSyntaxError,
     "`-` cannot appear in a proposition name", 3, 9, "write `my_prop`"),
    (H + "let my-x = wood\nformula wood", SpecSyntaxError, "`-` cannot appear in a `let` name",
     3, 7, "write `my_x`"),
    (H + "props café\nformula wood", SpecSyntaxError, "non-ASCII letter `é` in a name", 3, 10,
     "write `cafe`"),
    (H + "formula G(wood => F iron)", SpecSyntaxError, "`=>` is not an operator", 3, 16,
     "did you mean `->`"),
    (H + "formula wood until iron", SpecSyntaxError, "`until` is not an operator", 3, 14,
     "`a U b`"),
    (H + "formula seq(wood, iron) and G !wood", SpecSyntaxError, "`and` is not an operator",
     3, 25, "`a & b`"),
    ("task t\r\nprops a,\tb\r\nformula a U\r\n", SpecSyntaxError,
     "`U` needs a right operand", 3, 11, None),
    ("tsk t\n", SpecSyntaxError, "expected a statement, found `tsk`", 1, 1,
     "did you mean `task`?"),
    (H + "lett x = wood", SpecSyntaxError, "expected a statement, found `lett`", 3, 1,
     "did you mean `let`?"),
    ("task seq\nformula true", SpecSyntaxError, "`seq` is a keyword", 1, 6, None),
    (H + "props all\nformula wood", SpecSyntaxError, "`all` is a keyword", 3, 7, None),
    ("task\nprops a\nformula a", SpecSyntaxError,
     "expected a task name after `task`, found `props`", 2, 1, None),
    (H + "props a b\nformula a", SpecSyntaxError, "missing `,` before `b`", 3, 9, None),
    (H + "props a,\nformula a", SpecSyntaxError,
     "expected a proposition name after `,`, found `formula`", 4, 1, None),
    (H + "formula wood\n   iron", SpecSyntaxError, "missing operator before `iron`", 4, 4, None),
    (H + "formula wood ; iron", SpecSyntaxError, "unexpected character `;`", 3, 14, "no `;`"),
    (H + "formula wood = iron", SpecSyntaxError, "`=` is not an operator", 3, 14,
     "did you mean `<->` (equivalence)? `=` appears only in `let NAME = formula`"),
    (H + "formula seq(wood, F iron)", SpecValueError,
     "`F iron` cannot be an item of `seq`: pattern items are events or nested patterns", 3, 19,
     "seq(a, b) & G !c"),
    # a `let` is substituted before the item check, which points at the use
    (H + "let w = F wood\nformula seq(w, iron)", SpecValueError,
     "`w` cannot be an item of `seq`: pattern items are events or nested patterns", 4, 13,
     None),
    ("task T\nformula true", SpecSyntaxError, "unexpected character `T`", 1, 6, None),
]


@pytest.mark.parametrize(("text", "cls", "message", "line", "column", "hint"), SPEC_ERRORS)
def test_spec_errors(
    text: str, cls: type[SpecError], message: str, line: int, column: int, hint: str | None
) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(text, file="x.ltl")
    e = info.value
    assert type(e) is cls
    assert e.message == message
    assert (e.file, e.line, e.column) == ("x.ltl", line, column)
    assert e.source == text
    if hint is not None:
        assert e.hint is not None and hint in e.hint


def test_spec_error_format() -> None:
    with pytest.raises(SpecNameError) as info:
        parse_spec("task t\nprops wood, iron\nformula seq(wod, iron)", file="specs/t.ltl")
    assert info.value.format() == (
        "specs/t.ltl:3:13: error: undeclared proposition `wod`\n"
        "  formula seq(wod, iron)\n"
        "              ^\n"
        "hint: did you mean `wood`?"
    )


# --------------------------------------------------------------------------
# The shipped specs

SHIPPED = {
    "iron_sword": (("wood", "table", "stone", "iron"),
                   "seq(wood, table, stone, table, iron, table)"),
    "dungeon_quest": (("key", "chest", "shield", "dragon"),
                      "seq(all(seq(key, chest), shield), dragon)"),
    "blind_craftsman": (("wood", "factory", "home"),
                        "seq(repeat(3, seq(wood, factory)), home)"),
    "building_bridge": (("wood", "iron", "factory"), "seq(all(wood, iron), factory)"),
    "mountain_car_collection": (
        ("power_cell", "sensor_array", "data_crystal", "base_station"),
        "seq(power_cell, sensor_array, data_crystal, base_station)"),
    "warehouse_robotics": (("station", "zone", "item", "dock"),
                           "seq(station, zone, station, item, dock)"),
}


def test_exactly_the_shipped_specs() -> None:
    assert sorted(p.stem for p in SPECS.glob("*.ltl")) == sorted(SHIPPED)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_spec(name: str) -> None:
    path = SPECS / f"{name}.ltl"
    text = path.read_text(encoding="utf-8")
    assert text.startswith("#"), "each spec starts with a header comment"
    s = parse_spec(text, file=str(path))
    props, formula = SHIPPED[name]
    assert s.name == name
    assert s.props == props
    assert s.exclusive == (props,)
    expected = parse(formula)
    if s.formula != expected:
        # `let`s may nest the sequence; nested seq is the flat one (DESIGN 2.2)
        assert _flatten(s.formula) == expected


def _flatten(f: object) -> object:
    """Splice nested ``seq`` items into their parent (equivalent by DESIGN 2.2's semantics)."""
    if isinstance(f, Seq):
        items: list[object] = []
        for item in f.items:
            g = _flatten(item)
            items.extend(g.items if isinstance(g, Seq) else [g])
        return Seq(tuple(items))  # type: ignore[arg-type]
    return f
