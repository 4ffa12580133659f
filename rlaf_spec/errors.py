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
        """The text of the offending line, if known."""
        if self.source is None or self.line is None:
            return None
        # Count lines as the parser does: only \n ends one (not \x0c or \u2028).
        lines = self.source.split("\n")
        if 1 <= self.line <= len(lines):
            return lines[self.line - 1]
        return ""

    def format(self) -> str:
        """Render as ``FILE:LINE:COL: error: MESSAGE``, the line, a caret, a hint."""
        where = self.file or "<formula>"
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        out = [f"{where}: error: {self.message}"]
        text = self.source_line
        if text is not None:
            out.append(f"  {text}")
            col = max(1, self.column or 1)
            # Keep tabs so the caret lines up under the same character.
            pad = "".join(c if c == "\t" else " " for c in text[: col - 1])
            out.append(f"  {pad}^")
        if self.hint:
            out.append(f"hint: {self.hint}")
        return "\n".join(out)

    def __str__(self) -> str:
        return self.format()


class SpecSyntaxError(SpecError):
    """The text does not follow the grammar."""


class SpecNameError(SpecError):
    """A name is undeclared, declared twice, or used where it cannot be."""


class SpecValueError(SpecError):
    """A construct is well formed but not allowed (e.g. ``repeat(0, a)``)."""


class StateLimitError(SpecError):
    """Compilation would exceed ``max_states``."""
