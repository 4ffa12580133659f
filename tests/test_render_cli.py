"""Rendering and the spec commands of the CLI, run as a user runs them."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rlaf_learn.cli import main
from rlaf_spec import DFA, compile, load_spec
from rlaf_spec.render import to_dot, to_svg

ROOT = Path(__file__).parent.parent
SPECS = sorted((ROOT / "specs").glob("*.ltl"))


def test_dot_marks_accepting_sinks_and_guards():
    dot = to_dot(compile("!b U a"))
    assert "doublecircle" in dot and "fillcolor" in dot
    assert 'label="a"' in dot and "!a & !b" in dot


@pytest.mark.skipif(shutil.which("dot") is None and not __import__("os").environ.get("CI"),
                    reason="graphviz `dot` is not installed (make test installs it)")
def test_svg_renders():
    svg = to_svg(compile("seq(a, b)"))
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg


@pytest.mark.parametrize("spec", SPECS, ids=lambda p: p.stem)
def test_check_every_shipped_spec(spec, capsys):
    assert main(["check", str(spec)]) == 0
    out = capsys.readouterr().out
    assert f"{spec.stem}: ok" in out and "subgoal order" in out


def test_compile_json_is_the_contract(tmp_path):
    out = tmp_path / "dq.json"
    assert main(["compile", str(ROOT / "specs" / "dungeon_quest.ltl"), "--format", "json",
                 "-o", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["name"] == "dungeon_quest"
    assert data["props"] == ["chest", "dragon", "key", "shield"]
    assert data["initial"] == 0 and data["states"] == 7
    assert set(data) >= {"name", "props", "states", "initial", "accepting", "transitions"}
    assert all(set(t) == {"src", "dst", "guard"} for t in data["transitions"])
    assert DFA.from_json(data) == load_spec(ROOT / "specs" / "dungeon_quest.ltl").dfa


def test_compile_bare_formula(capsys):
    assert main(["compile", "--formula", "seq(a, b) & G !c", "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["states"] == 4 and data["props"] == ["a", "b", "c"]


def test_check_of_a_long_formula_keeps_its_summary_line_short(capsys):
    formula = " | ".join(["a"] * 500)
    assert main(["check", "--formula", formula]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.endswith(": ok (" + first.split("(")[-1]) and first.startswith("a | a")
    assert "..." in first and len(first) < 120


def test_compile_dot_and_render(tmp_path):
    assert main(["compile", "--formula", "F a", "--format", "dot", "-o",
                 str(tmp_path / "f.dot")]) == 0
    assert (tmp_path / "f.dot").read_text().startswith("digraph")
    if shutil.which("dot"):
        assert main(["render", str(SPECS[0]), "-o", str(tmp_path / "d.svg")]) == 0
        assert "<svg" in (tmp_path / "d.svg").read_text()


@pytest.mark.parametrize("text,where,message", [
    ("task t\nprops wood\nformula F wod\n", ":3:11:", "did you mean `wood`?"),
    ("task t\nprops a\nformula (a & F a\n", ":3:", "missing `)`"),
    ("task t\nprops a, b\nformula a U\n", ":3:", "`U` needs a right operand"),
])
def test_spec_errors_are_located_with_caret_and_exit_2(tmp_path, text, where, message):
    path = tmp_path / "bad.ltl"
    path.write_text(text)
    proc = subprocess.run([sys.executable, "-c", "import sys; from rlaf_learn.cli import main; "
                           "sys.exit(main())", "check", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    first = proc.stderr.splitlines()[0]
    assert first.startswith(str(path) + where) and ": error: " in first
    assert "^" in proc.stderr and message in proc.stderr


def test_missing_file_and_bad_usage_are_clear(capsys):
    assert main(["check", "/nonexistent/x.ltl"]) == 2
    assert "no such spec file" in capsys.readouterr().err
    assert main(["check"]) == 2
    assert "exactly one" in capsys.readouterr().err


def test_state_limit_from_the_cli(capsys):
    assert main(["check", "--formula", "F(a & X X X X X X X X b)", "--max-states", "40"]) == 2
    assert "max_states=40" in capsys.readouterr().err


# -- fuzzing the CLI: whatever the file holds, the answer is a summary or a located error --

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_SHIPPED = [p.read_text() for p in SPECS]


@st.composite
def mutated_specs(draw):
    text = draw(st.sampled_from(_SHIPPED))
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(["delete", "insert", "swap"]))
        if kind == "delete":
            text = text[:i] + text[i + 1:]
        elif kind == "insert":
            text = text[:i] + draw(st.sampled_from(list("()&|!,=#UXFGW \n") + ["seq(", "let"])
                                   ) + text[i:]
        elif i + 1 < len(text):
            text = text[:i] + text[i + 1] + text[i] + text[i + 2:]
    return text


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutated_specs())
def test_cli_on_mutated_specs_never_crashes(tmp_path, capsys, text):
    path = tmp_path / "fuzz.ltl"
    path.write_text(text)
    status = main(["check", str(path)])
    out, err = capsys.readouterr()
    assert status in (0, 2)
    if status == 2:
        first = err.splitlines()[0]
        assert first.startswith(f"{path}:") and ": error: " in first, err
    else:
        assert ": ok" in out


# -- output formats and files --

needs_dot = pytest.mark.skipif(shutil.which("dot") is None,
                               reason="graphviz `dot` is not installed (make test installs it)")


@needs_dot
@pytest.mark.parametrize(("suffix", "magic"), [
    (".svg", b"<?xml"), (".png", b"\x89PNG\r\n\x1a\n"), (".pdf", b"%PDF"), (".dot", b"digraph"),
    (".gv", b"digraph"), (".PNG", b"\x89PNG"),
])
def test_render_format_follows_the_suffix(tmp_path, suffix, magic):
    out = tmp_path / f"dfa{suffix}"
    assert main(["render", str(SPECS[0]), "-o", str(out)]) == 0
    assert out.read_bytes().startswith(magic)


@needs_dot
@pytest.mark.parametrize(("argv", "magic"), [
    (["-o", "{out}.svg"], b"<?xml"),
    (["-o", "{out}.json"], b"{"),
    (["-o", "{out}.png"], b"\x89PNG"),
    (["--format", "dot", "-o", "{out}.txt"], b"digraph"),  # no known suffix: --format decides
    (["--format", "json", "-o", "{out}.JSON"], b"{"),
])
def test_compile_format_from_suffix_or_flag(tmp_path, argv, magic):
    base = tmp_path / "dfa"
    argv = [a.format(out=base) for a in argv]
    assert main(["compile", "--formula", "seq(a, b)", *argv]) == 0
    assert Path(argv[-1]).read_bytes().startswith(magic)


def test_output_replaces_atomically_and_keeps_the_mode(tmp_path):
    out = tmp_path / "dfa.json"
    out.write_text("old")
    out.chmod(0o640)
    assert main(["compile", "--formula", "F a", "-o", str(out)]) == 0
    assert json.loads(out.read_text())["states"] == 2
    assert out.stat().st_mode & 0o777 == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["dfa.json"]  # no temporary file left


def test_output_through_a_symlink_writes_its_target(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "dfa.dot"
    link = tmp_path / "link.dot"
    link.symlink_to(target)
    assert main(["compile", "--formula", "F a", "-o", str(link)]) == 0
    assert link.is_symlink() and target.read_text().startswith("digraph")
