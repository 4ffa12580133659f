"""Error types of rlaf.

Every error rlaf raises on purpose derives from :class:`RlafError`.  Errors in
a spec (bad syntax, an undeclared proposition, a DFA that grows past its size
limit) are :class:`SpecError` subclasses; they carry where the problem is
(file, line, column, counted from 1) so that the CLI can print
``FILE:LINE:COL: error: MESSAGE`` with the offending line and a caret.
"""

from __future__ import annotations


class RlafError(Exception):
    """Root of all errors rlaf raises for a user's mistake."""


class SpecError(RlafError):
    """A problem with a spec or a formula, located in its source text.

    ``line`` and ``column`` count from 1; they are ``None`` when the problem
    has no single place (for example a DFA that is too large).
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        column: int | None = None,
        source: str | None = None,
        hint: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line
        self.column = column
        self.source = source
        self.hint = hint

    def with_file(self, file: str) -> SpecError:
        """Return this error, naming ``file`` as where it happened."""
        self.file = file
        return self

    @property
    def source_line(self) -> str | None:
        """The text of the offending line, if known (without its line break)."""
        if self.source is None or self.line is None:
            return None
        # Count lines as the parser does: only \n ends one (not \x0c or \u2028).
        start = 0
        for _ in range(self.line - 1):
            start = self.source.find("\n", start) + 1
            if start == 0:
                return ""
        end = self.source.find("\n", start)
        return self.source[start : end if end != -1 else len(self.source)].removesuffix("\r")

    def format(self) -> str:
        """Render as ``FILE:LINE:COL: error: MESSAGE``, the line, a caret, a hint.

        Whatever the text holds, the result is one error line, at most one line
        of source (cut to a window around the column, control characters shown
        as ``?``), a caret line and a hint line.
        """
        where = _clip(self.file or "<formula>")
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        out = [f"{where}: error: {_clip(self.message)}"]
        text = self.source_line
        if text is not None:
            col = max(1, self.column or 1)
            shown, col = _window(text, col)
            out.append(f"  {shown}")
            # Keep tabs so the caret lines up under the same character.
            pad = "".join(c if c == "\t" else " " for c in shown[: col - 1])
            out.append(f"  {pad}^")
        if self.hint:
            out.append(f"hint: {_clip(self.hint)}")
        return "\n".join(out)

    def __str__(self) -> str:
        return self.format()


#: Widest source line an error shows; longer lines are cut around the column.
_WINDOW = 100
#: Longest message or hint an error shows (they quote the user's text).
_MAX_MESSAGE = 400


def _printable(text: str) -> str:
    """``text`` with every control character (but tab) as ``?``, one for one."""
    return "".join(c if c.isprintable() or c == "\t" else "?" for c in text)


def _clip(text: str) -> str:
    """A one-line, bounded rendering of a message that may quote hostile text."""
    text = _printable(text).replace("\t", " ")
    return text if len(text) <= _MAX_MESSAGE else text[: _MAX_MESSAGE - 3] + "..."


def _window(line: str, col: int) -> tuple[str, int]:
    """The part of ``line`` to show around column ``col``, and the column within it."""
    line = _printable(line)
    if len(line) <= _WINDOW:
        return line, col
    start = max(0, min(col - 1 - _WINDOW // 2, len(line) - _WINDOW))
    shown = line[start : start + _WINDOW]
    prefix = "..." if start > 0 else ""
    suffix = "..." if start + _WINDOW < len(line) else ""
    return prefix + shown + suffix, col - start + len(prefix)


class SpecSyntaxError(SpecError):
    """The text does not follow the grammar."""


class SpecNameError(SpecError):
    """A name is undeclared, declared twice, or used where it cannot be."""


class SpecValueError(SpecError):
    """A construct is well formed but not allowed (e.g. ``repeat(0, a)``)."""


class SpecFileError(SpecError):
    """The spec file cannot be read: missing, a folder or FIFO, too large, not UTF-8.

    ``file`` names it; ``line`` and ``column`` are set only for bad UTF-8.
    """


class StateLimitError(SpecError):
    """Compilation would exceed ``max_states``."""
