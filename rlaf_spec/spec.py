"""Specs: a parsed `.ltl` file together with its compiled DFA.

``load_spec(path)`` is the usual entry point: it reads the file, parses it
(:func:`rlaf_spec.parser.parse_spec`), and compiles the formula over the
declared propositions and exclusive groups.  Errors name the file; a path that
is not a readable, regular UTF-8 file of at most :data:`MAX_SPEC_BYTES` is a
:class:`~rlaf_spec.errors.SpecFileError`, raised before anything blocks or
fills memory.
"""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from rlaf_spec.compile import DEFAULT_MAX_STATES, compile
from rlaf_spec.dfa import DFA
from rlaf_spec.errors import SpecError, SpecFileError
from rlaf_spec.formula import Formula
from rlaf_spec.parser import MAX_TEXT, SpecSource, parse_spec

__all__ = ["MAX_SPEC_BYTES", "Spec", "load_spec", "loads_spec", "read_spec_text"]

#: Largest spec file read; the parser's own limit (:data:`MAX_TEXT`) in bytes.
MAX_SPEC_BYTES = MAX_TEXT


@dataclass(frozen=True)
class Spec:
    """A task: its name, propositions, formula, and (compiled on first use) DFA."""

    source: SpecSource = field(repr=False)
    max_states: int = DEFAULT_MAX_STATES

    @property
    def name(self) -> str:
        return self.source.name

    @property
    def props(self) -> tuple[str, ...]:
        """The declared propositions, sorted (the DFA's alphabet)."""
        return tuple(sorted(self.source.props))

    @property
    def exclusive(self) -> tuple[frozenset[str], ...]:
        return tuple(frozenset(g) for g in self.source.exclusive)

    @property
    def formula(self) -> Formula:
        return self.source.formula

    @property
    def file(self) -> str | None:
        return self.source.file

    @cached_property
    def dfa(self) -> DFA:
        """The minimal DFA of the formula over the declared alphabet."""
        try:
            return compile(self.formula, props=self.props, max_states=self.max_states,
                           exclusive=self.exclusive, name=self.name)
        except SpecError as exc:
            raise (exc.with_file(self.file) if self.file else exc) from None

    def __repr__(self) -> str:
        return f"Spec(name={self.name!r}, props={list(self.props)}, formula='{self.formula}')"


def loads_spec(text: str, *, file: str | None = None,
               max_states: int = DEFAULT_MAX_STATES) -> Spec:
    """A spec from the text of a `.ltl` file."""
    return Spec(parse_spec(text, file=file), max_states=max_states)


def load_spec(path: str | Path, *, max_states: int = DEFAULT_MAX_STATES) -> Spec:
    """Read, parse and (lazily) compile the `.ltl` file at ``path``.

    >>> from pathlib import Path
    >>> import rlaf_spec
    >>> root = Path(rlaf_spec.__file__).parent.parent
    >>> spec = load_spec(root / "specs" / "dungeon_quest.ltl")
    >>> spec.name, spec.dfa.states
    ('dungeon_quest', 7)
    """
    p = Path(path)
    return loads_spec(read_spec_text(p), file=str(p), max_states=max_states)


_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def read_spec_text(path: str | Path) -> str:
    """The text of the spec file at ``path``: UTF-8, a leading BOM dropped, line ends as ``\\n``.

    Raises :class:`SpecFileError` naming the file when it is missing, a folder, not
    a regular file (a FIFO would block the read forever), unreadable, larger
    than :data:`MAX_SPEC_BYTES`, or not UTF-8 (located at the first bad byte).
    """
    name = str(path)

    def fail(message: str, hint: str | None = None) -> SpecError:
        return SpecFileError(message, file=name, hint=hint)

    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; fstat then
        # refuses it, and a file swapped in after a check is checked itself.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        parent = Path(path).parent
        hint = None if parent.is_dir() else f"the folder {parent} does not exist either"
        raise fail("no such spec file", hint) from None
    except IsADirectoryError:
        raise _folder_error(fail, Path(path)) from None
    except NotADirectoryError:
        raise fail("no such spec file: a part of the path is a file, not a folder") from None
    except PermissionError:
        raise fail("cannot read the spec file: permission denied") from None
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise fail(f"cannot open the spec file: {reason[:1].lower()}{reason[1:]}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise _folder_error(fail, Path(path))
        if not stat.S_ISREG(info.st_mode):
            kind = next((k for test, k in _KINDS if test(info.st_mode)), "not a regular file")
            raise fail(f"the spec is {kind}, not a regular file",
                       "give the path of a `.ltl` file")
        if info.st_size > MAX_SPEC_BYTES:
            raise fail(f"the spec file is {info.st_size:,} bytes; the limit is "
                       f"{MAX_SPEC_BYTES:,}", "a spec is a few lines; is this the right file?")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as f:
            fd = -1
            data = f.read(MAX_SPEC_BYTES + 1)
    except OSError as exc:
        if exc.errno == errno.EISDIR:
            raise _folder_error(fail, Path(path)) from None
        reason = exc.strerror or str(exc)
        raise fail(f"cannot read the spec file: {reason[:1].lower()}{reason[1:]}") from None
    finally:
        if fd != -1:
            os.close(fd)
    if len(data) > MAX_SPEC_BYTES:  # grew since fstat
        raise fail(f"the spec file is over {MAX_SPEC_BYTES:,} bytes, the limit")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _encoding_error(name, data, exc.start) from None
    text = text.removeprefix("\ufeff")  # editors on Windows write a byte-order mark
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _folder_error(fail: Callable[[str, str | None], SpecError], path: Path) -> SpecError:
    try:
        inside = sorted(q.name for q in path.iterdir() if q.suffix == ".ltl")[:3]
    except OSError:
        inside = []
    hint = ("give a spec file in it, e.g. " + ", ".join(str(path / n) for n in inside)
            if inside else "give the path of a `.ltl` file")
    return fail("the spec is a folder, not a file", hint)


def _encoding_error(name: str, data: bytes, start: int) -> SpecError:
    """Where the first byte that is not UTF-8 sits, as a located error."""
    line_start = data.rfind(b"\n", 0, start) + 1
    line = data.count(b"\n", 0, start) + 1
    column = len(data[line_start:start].decode("utf-8")) + 1
    return SpecFileError(
        f"the spec file is not UTF-8 text: invalid byte 0x{data[start]:02x}",
        file=name, line=line, column=column,
        source=data.decode("utf-8", errors="replace"),
        hint="save the file as UTF-8 (spec files use ASCII names; only comments may hold "
        "other characters)",
    )
