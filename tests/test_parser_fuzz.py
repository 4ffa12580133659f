"""Fuzzing the front end: whatever the text, `parse`/`parse_spec` return a value or raise a
located SpecError; no other exception (Lark's, IndexError, RecursionError, ...) escapes."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import formulas

from rlaf_spec.errors import SpecError
from rlaf_spec.formula import Formula, atoms
from rlaf_spec.parser import MAX_REPEAT, SpecSource, parse, parse_spec
from rlaf_spec.spec import load_spec

SPEC_TEXTS = [p.read_text(encoding="utf-8")
              for p in sorted((Path(__file__).resolve().parent.parent / "specs").glob("*.ltl"))]

TOKENS = [
    # operators and their near misses
    "!", "~", "&", "&&", "|", "||", "->", "<->", "<-", "=>", "-", "=", "U", "R", "W", "WX",
    "X", "F", "G", "(", ")", ",", "#", ";", "[", "\"",
    # keywords, names, numbers
    "true", "false", "last", "seq", "all", "repeat", "task", "props", "exclusive", "let",
    "formula", "a", "b", "wood", "Wood", "wod", "_x", "seq(", "all(", "repeat(", "0", "3", "12",
    # layout and odd characters
    " ", "\n", "\t", "\r\n", "# note\n", "é", "\x00", "\u2028", "\x0c",
]

soup = st.lists(st.sampled_from(TOKENS), max_size=25).map("".join)
spaced_soup = st.lists(st.sampled_from(TOKENS), max_size=25).map(" ".join)
chars = st.text(st.sampled_from("".join(t for t in TOKENS if len(t) == 1) + "abcFGXUWR()"),
                max_size=30)


@st.composite
def mutated(draw: st.DrawFn, base: st.SearchStrategy[str]) -> str:
    """``base`` text with a few deletions, insertions, swaps and duplications."""
    text = draw(base)
    for _ in range(draw(st.integers(1, 4))):
        n = len(text)
        kind = draw(st.sampled_from(["delete", "insert", "swap", "duplicate"]))
        i = draw(st.integers(0, n))
        if kind == "delete" and n:
            j = draw(st.integers(i, min(n, i + 8)))
            text = text[:i] + text[j:]
        elif kind == "insert":
            text = text[:i] + draw(st.sampled_from(TOKENS)) + text[i:]
        elif kind == "swap" and n >= 2:
            i, j = sorted((min(i, n - 1), draw(st.integers(0, n - 1))))
            text = text[:i] + text[j] + text[i + 1 : j] + text[i] + text[j + 1 :]
        elif kind == "duplicate" and n:
            j = draw(st.integers(i, min(n, i + 20)))
            text = text[:j] + text[i:j] + text[j:]
    return text


printed = formulas().map(str)


def _located(e: SpecError, text: str) -> None:
    lines = text.split("\n")
    assert e.line is not None and e.column is not None, e
    assert 1 <= e.line <= len(lines), (e.line, e)
    assert 1 <= e.column <= len(lines[e.line - 1]) + 1, (e.column, e)
    assert e.source == text
    assert e.message and e.format().count("\n") >= 2  # message, line, caret


def _check(fn: Callable[[str], object], text: str) -> object | None:
    try:
        return fn(text)
    except SpecError as e:
        _located(e, text)
        return None


def _check_formula(text: str) -> None:
    f = _check(parse, text)
    if f is not None:
        assert isinstance(f, Formula)
        assert parse(str(f)) == f  # whatever parses, prints back to itself


def _check_spec(text: str) -> None:
    s = _check(parse_spec, text)
    if s is not None:
        assert isinstance(s, SpecSource)
        assert atoms(s.formula) <= set(s.props)
        assert all(set(g) <= set(s.props) and len(g) >= 2 for g in s.exclusive)


@settings(max_examples=400)
@given(st.one_of(soup, spaced_soup, chars, mutated(printed), mutated(spaced_soup)))
def test_parse_never_escapes(text: str) -> None:
    _check_formula(text)


@settings(max_examples=400)
@given(st.one_of(mutated(st.sampled_from(SPEC_TEXTS)), soup, spaced_soup, chars))
def test_parse_spec_never_escapes(text: str) -> None:
    _check_spec(text)


@settings(max_examples=200)
@given(st.sampled_from(SPEC_TEXTS), spaced_soup)
def test_spec_with_a_soup_formula(spec: str, tail: str) -> None:
    # Keep the declarations, replace the formula with noise.
    head = spec[: spec.index("formula")]
    _check_spec(head + "formula " + tail)


# --------------------------------------------------------------------------
# Hostile inputs: deep nesting, huge counts, random bytes

_OPENERS = {"!": "", "~": "", "X ": "", "WX ": "", "F ": "", "G ": "", "(": ")",
            "seq(": ")", "all(": ")", "repeat(2, ": ")", "a & ": "", "a U ": "", "a -> ": ""}


@st.composite
def deep(draw: st.DrawFn) -> str:
    """A formula nested up to 20,000 deep, sometimes broken at one place."""
    layers = draw(st.lists(st.sampled_from(sorted(_OPENERS)), min_size=1, max_size=4))
    depth = draw(st.integers(1, 20_000))
    core = draw(st.sampled_from(["a", "a | b", "F a", "true", "last", ""]))
    text = "".join(layers) * depth + core + "".join(_OPENERS[x] for x in reversed(layers)) * depth
    if draw(st.booleans()):
        i = draw(st.integers(0, len(text)))
        text = text[:i] + draw(st.sampled_from(["", ")", "(", "&", "=>", "\x00", "é"])) + text[
            i + draw(st.integers(0, 2)):]
    return text


@settings(max_examples=30, deadline=None)
@given(deep())
def test_deep_nesting_never_escapes(text: str) -> None:
    _check(parse, text)  # no RecursionError: a Formula or a located SpecError


counts = st.one_of(st.integers(0, 10**40).map(str), st.text("0123456789", min_size=1,
                                                             max_size=6000))


@settings(max_examples=100, deadline=None)
@given(counts, st.sampled_from(["a", "seq(a, b)", "F a", ""]))
def test_huge_repeat_counts(count: str, item: str) -> None:
    text = f"repeat({count}, {item})"
    f = _check(parse, text)
    if f is not None:
        assert 1 <= int(count) <= MAX_REPEAT


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=200), st.binary(max_size=200).map(lambda b: b.decode("latin-1"))))
def test_random_text_never_escapes(text: str) -> None:
    _check_formula(text)
    _check_spec(text)


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(st.binary(max_size=300),
                 st.sampled_from(SPEC_TEXTS).map(lambda t: t.encode()).flatmap(
                     lambda b: st.tuples(st.just(b), st.integers(0, len(b)), st.binary(
                         min_size=1, max_size=4))).map(lambda t: t[0][:t[1]] + t[2] + t[0][t[1]:])))
def test_spec_files_of_random_bytes(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "fuzz.ltl"
    path.write_bytes(data)
    try:
        spec = load_spec(path)
    except SpecError as e:
        assert e.file == str(path)
        if e.line is not None:
            assert e.source is not None and e.format().count("\n") >= 2
        return
    assert spec.name
