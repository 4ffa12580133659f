"""Specs: a parsed `.ltl` file together with its compiled DFA.

``load_spec(path)`` is the usual entry point: it reads the file, parses it
(:func:`rlaf_spec.parser.parse_spec`), and compiles the formula over the
declared propositions and exclusive groups.  Errors name the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from rlaf_spec.compile import DEFAULT_MAX_STATES, compile
from rlaf_spec.dfa import DFA
from rlaf_spec.errors import SpecError
from rlaf_spec.formula import Formula
from rlaf_spec.parser import SpecSource, parse_spec

__all__ = ["Spec", "load_spec", "loads_spec"]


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
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(f"no such spec file: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read spec file {p}: {exc}") from None
    return loads_spec(text, file=str(p), max_states=max_states)
