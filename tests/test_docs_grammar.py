"""docs/spec-language.md stays true: its grammars are the shipped ones, its tables match the
compiler."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import rlaf_spec
from rlaf_spec.parser import grammar_text, parse_spec

ROOT = Path(__file__).resolve().parent.parent
DOC = (ROOT / "docs" / "spec-language.md").read_text(encoding="utf-8")


def _section(title: str) -> str:
    start = DOC.index(title)
    nxt = DOC.find("\n## ", start + len(title))
    return DOC[start : nxt if nxt != -1 else len(DOC)]


def _code(cell: str) -> str:
    """The text of a table cell's code span (GitHub tables escape `|` as `\\|`)."""
    m = re.fullmatch(r"\s*`(.*)`\s*", cell)
    assert m, cell
    return m.group(1).replace("\\|", "|")


def _rows(section: str) -> list[list[str]]:
    """The body rows of the markdown tables in ``section``, split into cells."""
    rows = []
    for line in section.splitlines():
        if line.startswith("| `"):
            rows.append(re.split(r"(?<!\\)\|", line.strip())[1:-1])
    return rows


def test_doc_shows_both_grammars_verbatim() -> None:
    blocks = re.findall(r"^```lark\n(.*?)^```$", DOC, flags=re.S | re.M)
    assert blocks == [
        (ROOT / "grammars" / "ltlf.lark").read_text(encoding="utf-8"),
        (ROOT / "grammars" / "spec.lark").read_text(encoding="utf-8"),
    ]


def test_packaged_grammars_are_the_files() -> None:
    for name in ("ltlf", "spec"):
        assert grammar_text(name) == (ROOT / "grammars" / f"{name}.lark").read_text("utf-8")


DFA_ROWS = _rows(_section("## Operators and their DFAs"))


def test_dfa_table_covers_every_operator() -> None:
    formulas = " ".join(_code(r[0]) for r in DFA_ROWS)
    for op in ("!", "X", "WX", "F", "G", "&", "|", "->", "<->", "U", "R", "W",
               "true", "false", "last", "seq(", "all(", "repeat("):
        assert op in formulas, op


@pytest.mark.parametrize("row", DFA_ROWS, ids=[_code(r[0]) for r in DFA_ROWS])
def test_dfa_table_state_counts(row: list[str]) -> None:
    formula, _meaning, states = row
    assert rlaf_spec.compile(_code(formula)).states == int(states)


def test_dfa_figures_exist() -> None:
    for path in re.findall(r"\]\((figures/ops/[a-z_]+\.svg)\)", DOC):
        assert (ROOT / "docs" / path).read_text(encoding="utf-8").lstrip().startswith("<?xml")


EXAMPLE_ROWS = _rows(_section("### Worked examples"))


@pytest.mark.parametrize("row", EXAMPLE_ROWS, ids=[" ".join(r[:2]) for r in EXAMPLE_ROWS])
def test_worked_examples(row: list[str]) -> None:
    pattern, trace, verdict, _why = row
    letters = [{p.strip() for p in part.split(",") if p.strip()}
               for part in re.findall(r"\{([^}]*)\}", _code(trace))]
    assert rlaf_spec.compile(_code(pattern)).accepts(letters) == (verdict.strip() == "yes")


def _printed_examples() -> list[str]:
    section = _section("## Errors")
    block = section[section.index("More of them as printed:"):]
    text = re.search(r"```text\n(.*?)```", block, flags=re.S)
    assert text
    return [e for e in text.group(1).strip().split("\n\n") if e.startswith("<formula>")]


@pytest.mark.parametrize("example", _printed_examples(), ids=lambda e: e.split("\n")[1].strip())
def test_printed_errors_are_what_the_parser_prints(example: str) -> None:
    source = example.split("\n")[1][2:]
    with pytest.raises(rlaf_spec.SpecError) as info:
        rlaf_spec.parse(source)
    assert info.value.format() == example


def _message_rows() -> list[list[str]]:
    section = _section("## Errors")
    table = section[: section.index("Problems with the file itself")]
    return [re.split(r"(?<!\\)\|", line.strip())[1:-1] for line in table.splitlines()
            if line.startswith("| ") and not line.startswith("| message")
            and "`" in line.split("|")[2]]  # rows with an example


@pytest.mark.parametrize("row", _message_rows(), ids=lambda r: r[0].strip())
def test_error_table_messages_are_what_the_parser_says(row: list[str]) -> None:
    """The first example of each row (alone, or all of them as lines of a spec) gives the
    row's message."""
    message = row[0].strip().replace("\\|", "|").replace("`", "")
    examples = [e.replace("\\|", "|") for e in re.findall(r"`([^`]+)`", row[1])]
    head = "task t\nprops a, b, wood, iron\n"
    body = "\n".join(examples)
    attempts = [
        (rlaf_spec.parse, examples[0]),
        (parse_spec, examples[0]),
        (parse_spec, head + examples[0] + ("" if "formula" in examples[0] else "\nformula a")),
        (parse_spec, head + "formula " + examples[0]),
        (parse_spec, head + body + ("" if "formula" in body else "\nformula a")),
    ]
    said = []
    for fn, text in attempts:
        try:
            fn(text)
        except rlaf_spec.SpecError as e:
            said.append(e.message.replace("`", ""))
    assert message in said, said
