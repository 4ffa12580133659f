"""Every bad input to `rlaf check / compile / render` ends in one located error line, exit 2.

Run the way a user runs them (the `rlaf` dispatcher, in-process; a subprocess where
blocking or a traceback on the real console is the risk). For each case: exit status 2,
exactly one line with `error:`, no traceback, and for a mistake inside a spec the
offending line with a caret under the column.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from rlaf_learn.cli import main
from rlaf_spec.errors import SpecFileError
from rlaf_spec.parser import MAX_REPEAT
from rlaf_spec.spec import MAX_SPEC_BYTES, load_spec

ROOT = Path(__file__).resolve().parent.parent
#: `rlaf` in a fresh interpreter, whatever the console script is called.
RLAF = [sys.executable, "-c", "import sys; from rlaf_learn.cli import main; sys.exit(main())"]
H = "task t\nprops a, b, c\n"
OK = H + "formula seq(a, b) & G !c\n"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def _one_error(err: str) -> str:
    """The single `error:` line of ``err`` (asserting there is exactly one, no traceback)."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    return lines[0]


def _caret(err: str, column: int) -> None:
    """``err`` shows the source line and, below it, a caret under ``column``."""
    rows = err.splitlines()
    i = next(i for i, r in enumerate(rows) if "error:" in r)
    assert rows[i + 1].startswith("  "), err
    # one pad character per character before the column (tabs kept as tabs)
    assert rows[i + 2] == "  " + rows[i + 2][2:].rstrip("^") + "^", err
    assert rows[i + 2].index("^") == 2 + column - 1, err


# --------------------------------------------------------------------------
# Mistakes inside a spec file: (text, line, column, message, hint)

SPEC_CASES = [
    ("implies-arrow", H + "formula G(a => F b)\n", 3, 13, "`=>` is not an operator",
     "did you mean `->`"),
    ("task-dash", "task my-task\nprops a\nformula a\n", 1, 8,
     "`-` cannot appear in a task name", "`my_task`"),
    ("task-words", "task my task\nprops a\nformula a\n", 1, 9,
     "a task name is one identifier", "`task my_task`"),
    ("until-word", H + "formula a until b\n", 3, 11, "`until` is not an operator", "`U`"),
    ("and-word", H + "formula seq(a, b) and c\n", 3, 19, "`and` is not an operator", "`&`"),
    ("or-word", H + "formula a or b\n", 3, 11, "`or` is not an operator", "`|`"),
    ("not-word", H + "formula not a\n", 3, 9, "`not` is not an operator", "`!`"),
    ("implies-word", H + "formula a implies b\n", 3, 11, "`implies` is not an operator",
     "`->`"),
    ("iff-word", H + "formula a iff b\n", 3, 11, "`iff` is not an operator", "`<->`"),
    ("triple-and", H + "formula a &&& b\n", 3, 11, "`&&&` is not an operator", "`&`"),
    ("until-no-right", H + "formula a U\n", 3, 11, "`U` needs a right operand", "a U b"),
    ("unclosed-paren", H + "formula (a & b\n", 3, 15, "missing `)`", "never closed"),
    ("extra-paren", H + "formula (a & b))\n", 3, 16, "unmatched `)`", "remove it"),
    ("empty-seq", H + "formula seq()\n", 3, 13, "`seq` needs at least one item", None),
    ("repeat-zero", H + "formula repeat(0, a)\n", 3, 16, "`repeat` needs a count of at least 1",
     None),
    ("repeat-swapped", H + "formula repeat(a, 3)\n", 3, 16, "`repeat` needs a count first",
     "the count comes first"),
    ("repeat-huge", H + f"formula repeat({MAX_REPEAT + 1}, a)\n", 3, 16,
     f"above the limit of {MAX_REPEAT}", f"at most {MAX_REPEAT}"),
    ("unknown-function", H + "formula sequence(a, b)\n", 3, 9,
     "`sequence` is not a pattern", "did you mean `seq(...)`?"),
    ("uppercase-atom", H + "formula Wood\n", 3, 9, "unexpected character `W`",
     "atoms are lower case"),
    ("keyword-prop", "task t\nprops seq, a\nformula a\n", 2, 7, "`seq` is a keyword", None),
    ("duplicate-prop", H + "props a\nformula a\n", 3, 7, "proposition `a` is declared twice",
     "first declared at line 2, column 7"),
    ("exclusive-undeclared", H + "exclusive a, d\nformula a\n", 3, 14,
     "undeclared proposition `d` in an `exclusive` group", None),
    ("let-cycle", H + "let x = y\nlet y = x\nformula x\n", 3, 9, "`y` is used before its `let`",
     "never cyclic"),
    ("let-self", H + "let x = x | a\nformula x\n", 3, 9, "`x` is used in its own definition",
     None),
    ("let-twice", H + "let x = a\nlet x = b\nformula x\n", 4, 5, "`x` is already defined",
     "line 3, column 5"),
    ("empty-file", "", 1, 1, "the spec is empty", "`task NAME`"),
    ("only-comments", "# nothing yet\n", 1, 1, "the spec has only comments", None),
    ("two-formulas", H + "formula a\nformula b\n", 4, 1,
     "a spec has one `formula` statement; this is a second one", "line 3, column 1"),
    ("tabs", "task t\nprops a,\tb\nformula\ta\t&\n", 3, 11, "`&` needs a right operand", None),
    ("crlf", "task t\r\nprops a, b\r\nformula a U\r\n", 3, 11, "`U` needs a right operand",
     None),
    ("bom", "\ufefftask t\nprops a\nformula F a U\n", 3, 13, "`U` needs a right operand", None),
    ("non-ascii", H + "formula a & café\n", 3, 16, "non-ASCII letter `é` in a name",
     "write `cafe`"),
    ("misspelt-prop", H + "formula F d\n", 3, 11, "undeclared proposition `d`", None),
    ("did-you-mean", "task t\nprops wood\nformula F wod\n", 3, 11,
     "undeclared proposition `wod`", "did you mean `wood`?"),
    ("nul-byte", H + "formula a\x00\n", 3, 10, "unexpected control character U+0000", None),
    ("pattern-item", H + "formula seq(a, F b)\n", 3, 16, "cannot be an item of `seq`", None),
    ("escape-sequence", H + "formula a & \x1b[31m\n", 3, 13, "unexpected control character",
     None),
]


@pytest.mark.parametrize(("text", "line", "column", "message", "hint"),
                         [c[1:] for c in SPEC_CASES], ids=[c[0] for c in SPEC_CASES])
def test_spec_mistake(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str,
                      line: int, column: int, message: str, hint: str | None) -> None:
    path = tmp_path / "bad.ltl"
    path.write_bytes(text.encode("utf-8"))
    status, out, err = _run(["check", str(path)], capsys)
    assert status == 2 and out == ""
    first = _one_error(err)
    assert first.startswith(f"{path}:{line}:{column}: error: "), err
    assert message in first, err
    _caret(err, column)
    if hint is not None:
        assert "hint: " in err and hint in err.split("hint: ", 1)[1], err
    # the caret line is the third of the report; at most four lines in all
    assert len(err.strip("\n").splitlines()) <= 4, err


@pytest.mark.parametrize(("formula", "message"), [
    ("G(a => F b)", "`=>` is not an operator"),
    ("a U", "`U` needs a right operand"),
    ("", "expected a formula, found end of input"),
    ("!" * 100_000, "`!` needs an operand"),
    ("(" * 100_000 + "a", "missing `)`"),
    (f"repeat({'9' * 5000}, a)", "above the limit"),
])
def test_formula_mistake(capsys: pytest.CaptureFixture[str], formula: str,
                         message: str) -> None:
    status, out, err = _run(["check", "--formula", formula], capsys)
    assert status == 2 and out == ""
    first = _one_error(err)
    assert first.startswith("<formula>:1:") and message in first, err
    assert max(len(line) for line in err.splitlines()) < 500  # long lines are cut


# --------------------------------------------------------------------------
# The spec file itself


def _fifo(tmp: Path) -> Path:
    path = tmp / "pipe.ltl"
    os.mkfifo(path)
    return path


def _bad_utf8(tmp: Path) -> Path:
    path = tmp / "latin1.ltl"
    path.write_bytes(b"task t\nprops a\n# caf\xe9\nformula F a\n")
    return path


def _folder(tmp: Path) -> Path:
    (tmp / "specs").mkdir()
    (tmp / "specs" / "one.ltl").write_text(OK)
    return tmp / "specs"


def _huge(tmp: Path) -> Path:
    path = tmp / "huge.ltl"
    path.write_text("#" * (MAX_SPEC_BYTES + 1))
    return path


def _under_a_file(tmp: Path) -> Path:
    (tmp / "s.ltl").write_text(OK)
    return tmp / "s.ltl" / "x.ltl"


def _unreadable(tmp: Path) -> Path:
    path = tmp / "secret.ltl"
    path.write_text(OK)
    path.chmod(0)
    return path


FILE_CASES = [
    ("missing", lambda tmp: tmp / "nope.ltl", "no such spec file"),
    ("missing-folder", lambda tmp: tmp / "no" / "x.ltl", "no such spec file"),
    ("folder", _folder, "the spec is a folder, not a file"),
    ("fifo", _fifo, "the spec is a FIFO (named pipe), not a regular file"),
    ("device", lambda tmp: Path(os.devnull), "the spec is a character device"),
    ("huge", _huge, f"the limit is {MAX_SPEC_BYTES:,}"),
    ("under-a-file", _under_a_file, "a part of the path is a file"),
    ("unreadable", _unreadable, "permission denied"),
]


@pytest.mark.parametrize(("make", "message"), [c[1:] for c in FILE_CASES],
                         ids=[c[0] for c in FILE_CASES])
def test_bad_spec_file(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                       monkeypatch: pytest.MonkeyPatch, make: Callable[[Path], Path],
                       message: str) -> None:
    path = make(tmp_path)
    if message == "permission denied" and os.geteuid() == 0:
        # Root reads any file (CI runs as root): the OS's refusal, simulated.
        real_open = os.open

        def refuse(p: Any, flags: int, *args: Any, **kwargs: Any) -> int:
            if Path(p) == path:
                raise PermissionError(13, "Permission denied", str(p))
            return real_open(p, flags, *args, **kwargs)

        monkeypatch.setattr(os, "open", refuse)
    if path.is_fifo():
        # In a subprocess with a timeout: a FIFO opened for reading may block forever.
        proc = subprocess.run([*RLAF, "check", str(path)], capture_output=True, text=True,
                              timeout=120)
        status, out, err = proc.returncode, proc.stdout, proc.stderr
    else:
        status, out, err = _run(["check", str(path)], capsys)
    assert status == 2 and out == ""
    first = _one_error(err)
    assert first.startswith(f"{path}: error: "), err  # the file's name, not <formula>
    assert message in first, err


@pytest.mark.parametrize("make", [c[1] for c in FILE_CASES if c[0] not in ("fifo", "unreadable")],
                         ids=[c[0] for c in FILE_CASES if c[0] not in ("fifo", "unreadable")])
def test_file_errors_from_python_are_spec_file_errors(tmp_path: Path,
                                                      make: Callable[[Path], Path]) -> None:
    path = make(tmp_path)
    with pytest.raises(SpecFileError) as info:
        load_spec(path)
    assert info.value.file == str(path) and info.value.line is None


def test_bad_utf8_is_located(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _bad_utf8(tmp_path)
    status, _, err = _run(["check", str(path)], capsys)
    assert status == 2
    first = _one_error(err)
    assert first.startswith(f"{path}:3:6: error: the spec file is not UTF-8 text"), err
    assert "0xe9" in first
    _caret(err, 6)


# --------------------------------------------------------------------------
# Output files: never over the spec, never into a missing folder


def _spec(tmp: Path) -> Path:
    path = tmp / "s.ltl"
    path.write_text(OK)
    return path


OUTPUT_CASES = [
    # (id, argv after the spec, how to prepare, message)
    ("compile-onto-spec", ["compile", "{spec}", "-o", "{spec}"], None, "it is the spec file"),
    ("compile-onto-spec-json", ["compile", "{spec}", "--format", "json", "-o", "{spec}"],
     None, "it is the spec file"),
    ("render-onto-spec", ["render", "{spec}", "-o", "{spec}"], None, "it is the spec file"),
    ("other-spelling", ["compile", "{spec}", "--format", "json", "-o", "{tmp}/./x/../s.ltl"],
     "mkdir x", "it is the spec file"),
    ("symlink", ["compile", "{spec}", "--format", "dot", "-o", "{tmp}/link.dot"],
     "symlink", "it is the spec file"),
    ("hard-link", ["compile", "{spec}", "--format", "dot", "-o", "{tmp}/hard.dot"],
     "hardlink", "it is the spec file"),
    ("spec-through-symlink", ["compile", "{tmp}/link.dot", "--format", "json", "-o", "{spec}"],
     "symlink", "it is the spec file"),
    ("missing-folder", ["compile", "{spec}", "-o", "{tmp}/none/x.json"], None,
     "the folder {tmp}/none does not exist"),
    ("under-a-file", ["compile", "{spec}", "-o", "{spec}/x.json"], None,
     "{spec} is a file, not a folder"),
    ("into-a-folder", ["render", "{spec}", "-o", "{tmp}"], None, "it is a folder"),
    ("render-png-missing-folder", ["render", "{spec}", "-o", "{tmp}/none/x.png"], None,
     "does not exist"),
    ("render-unknown-suffix", ["render", "{spec}", "-o", "{tmp}/x.txt"], None,
     "cannot tell the format of {tmp}/x.txt from its suffix (`.txt`); use one of .dot, .gv, "
     ".svg, .png, .pdf"),
    ("render-no-suffix", ["render", "{spec}", "-o", "{tmp}/x"], None, "(no suffix)"),
    ("render-json", ["render", "{spec}", "-o", "{tmp}/x.json"], None,
     "render draws pictures"),
    ("compile-suffix-mismatch", ["compile", "{spec}", "--format", "json", "-o", "{tmp}/x.svg"],
     None, "named as an SVG file but --format is json"),
    ("compile-unknown-suffix", ["compile", "{spec}", "-o", "{tmp}/x.txt"], None,
     "or give --format"),
    ("formula-missing-folder", ["compile", "--formula", "F a", "-o", "{tmp}/none/f.json"],
     None, "does not exist"),
    ("both-sources", ["check", "{spec}", "--formula", "F a"], None, "exactly one"),
    ("no-source", ["check"], None, "exactly one"),
    ("max-states-zero", ["check", "{spec}", "--max-states", "0"], None, "at least 1"),
    ("max-states-word", ["check", "{spec}", "--max-states", "many"], None, "whole number"),
]


def _prepare(tmp: Path, spec: Path, how: str | None) -> None:
    if how == "mkdir x":
        (tmp / "x").mkdir()
    elif how == "symlink":
        (tmp / "link.dot").symlink_to(spec)
    elif how == "hardlink":
        os.link(spec, tmp / "hard.dot")


@pytest.mark.parametrize(("argv", "how", "message"), [c[1:] for c in OUTPUT_CASES],
                         ids=[c[0] for c in OUTPUT_CASES])
def test_bad_output(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str],
                    how: str | None, message: str) -> None:
    spec = _spec(tmp_path)
    _prepare(tmp_path, spec, how)
    before = sorted(p.name for p in tmp_path.iterdir())
    fill = {"spec": str(spec), "tmp": str(tmp_path)}
    try:
        status = main([a.format(**fill) for a in argv])
    except SystemExit as exc:  # argparse's usage errors
        status = int(exc.code or 0)
    out, err = capsys.readouterr()
    assert status == 2 and out == ""
    assert message.format(**fill) in _one_error(err), err
    assert spec.read_text() == OK  # the spec is never overwritten
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing left behind


def test_unwritable_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = _spec(tmp_path)
    if os.geteuid() == 0:
        target = "/proc/rlaf-test.json"  # even root cannot create files there
    else:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        target = str(locked / "x.json")
    status, _, err = _run(["compile", str(spec), "-o", target], capsys)
    assert status == 2
    assert _one_error(err).startswith(f"rlaf: error: cannot write {target}: "), err


def test_read_only_output_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "dfa.json"
    out.write_text("keep")
    out.chmod(0o444)
    if os.geteuid() == 0:  # root may write any file (CI runs as root): the OS's answer, simulated
        real_access = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == out
                            else real_access(p, mode, **kw))
    status, _, err = _run(["compile", "--formula", "F a", "-o", str(out)], capsys)
    assert status == 2 and "read-only" in _one_error(err)
    assert out.read_text() == "keep"


def test_dash_is_stdout(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _run(["compile", "--formula", "F a", "-o", "-"], capsys)
    assert status == 0 and '"states": 2' in out


def test_fifo_spec_from_the_real_console(tmp_path: Path) -> None:
    rlaf = shutil.which("rlaf", path=str(Path(sys.executable).parent))
    if rlaf is None:
        pytest.skip("the rlaf console script is not installed")
    proc = subprocess.run([rlaf, "render", str(_fifo(tmp_path)), "-o", str(tmp_path / "x.svg")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "FIFO" in _one_error(proc.stderr)
    assert not (tmp_path / "x.svg").exists()


# --------------------------------------------------------------------------
# Deep and hostile formulas through the whole pipeline


@pytest.mark.parametrize("formula", [
    "!" * 100_000 + "a",
    "X " * 2_000 + "a",
    "(" * 60_000 + "a" + ")" * 60_000,  # Linux takes at most 128 KiB in one argument
    " & ".join(["a"] * 20_000),
], ids=["not", "next", "parens", "and-chain"])
def test_deep_formulas_never_show_a_traceback(capsys: pytest.CaptureFixture[str],
                                              formula: str) -> None:
    # In-process: a RecursionError anywhere in the pipeline would fail the test.
    status, out, err = _run(["compile", "--formula", formula, "--format", "json"], capsys)
    assert status in (0, 2)
    if status == 2:
        _one_error(err)
    else:
        assert '"states"' in out
