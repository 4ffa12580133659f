"""Hypothesis strategies shared by the property tests: formulas, patterns, traces.

Formulas cover every AST node (constants, all operators, the ``seq``/``all``/
``repeat`` sugar) but stay small: depth at most ``max_depth`` (default 4),
patterns of one to three items, ``repeat`` counts 1..3, so that compiling a
drawn formula takes milliseconds. Pattern items follow the language's rule:
an event (a propositional formula) or a nested pattern.

Leaves come first in every ``one_of``, so Hypothesis shrinks towards atoms.
"""

from __future__ import annotations

from collections.abc import Sequence

from hypothesis import strategies as st

from rlaf_spec.formula import (
    FALSE,
    LAST,
    TRUE,
    AllOf,
    Always,
    And,
    Atom,
    Eventually,
    Formula,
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

__all__ = ["DEFAULT_PROPS", "formulas", "letters", "patterns", "propositional", "traces"]

DEFAULT_PROPS = ("a", "b", "c", "d", "e")

_UNARY = (Not, Next, WeakNext, Eventually, Always)
_BINARY = (And, Or, Implies, Iff, Until, Release, WeakUntil)
_BOOLEAN_BINARY = (And, Or, Implies, Iff)
_MAX_ITEMS = 3
_MAX_REPEAT = 3


def _atoms(props: Sequence[str]) -> st.SearchStrategy[Formula]:
    return st.sampled_from([Atom(p) for p in props])


def propositional(
    props: Sequence[str] = DEFAULT_PROPS, max_depth: int = 3
) -> st.SearchStrategy[Formula]:
    """Propositional formulas over ``props``: atoms, ``true``/``false``, ``! & | -> <->``.

    ``max_depth`` counts nodes on the longest root-to-leaf path (an atom has depth 1).
    """
    leaves = st.one_of(_atoms(props), st.just(TRUE), st.just(FALSE))
    if max_depth <= 1:
        return leaves
    sub = propositional(props, max_depth - 1)
    return st.one_of(
        leaves,
        st.builds(Not, sub),
        *(st.builds(op, sub, sub) for op in _BOOLEAN_BINARY),
    )


def patterns(
    props: Sequence[str] = DEFAULT_PROPS, max_depth: int = 3
) -> st.SearchStrategy[Formula]:
    """``seq``/``all``/``repeat`` patterns whose items are events or nested patterns.

    Needs ``max_depth >= 2`` (a pattern and its items).
    """
    if max_depth < 2:
        raise ValueError("a pattern needs max_depth >= 2")
    item = (
        propositional(props, max_depth - 1)
        if max_depth == 2
        else st.one_of(propositional(props, max_depth - 1), patterns(props, max_depth - 1))
    )
    items = st.lists(item, min_size=1, max_size=_MAX_ITEMS).map(tuple)
    return st.one_of(
        st.builds(Seq, items),
        st.builds(AllOf, items),
        st.builds(Repeat, st.integers(1, _MAX_REPEAT), item),
    )


def formulas(
    props: Sequence[str] = DEFAULT_PROPS, max_depth: int = 4
) -> st.SearchStrategy[Formula]:
    """LTLf formulas over ``props`` using every construct of the language.

    >>> from hypothesis import given
    >>> @given(formulas(("a", "b"), max_depth=3))
    ... def test(f):
    ...     assert isinstance(f, Formula)
    >>> test()
    """
    leaves = st.one_of(_atoms(props), st.sampled_from([TRUE, FALSE, LAST]))
    if max_depth <= 1:
        return leaves
    sub = formulas(props, max_depth - 1)
    return st.one_of(
        leaves,
        *(st.builds(op, sub) for op in _UNARY),
        *(st.builds(op, sub, sub) for op in _BINARY),
        patterns(props, max_depth),
    )


def letters(
    props: Sequence[str] = DEFAULT_PROPS, *, exclusive: bool = False
) -> st.SearchStrategy[frozenset[str]]:
    """One position of a trace: the set of propositions that hold.

    With ``exclusive=True`` at most one holds (the alphabet of a spec whose
    propositions form one ``exclusive`` group).
    """
    if exclusive:
        return st.one_of(st.just(frozenset()), st.sampled_from(props).map(lambda p: frozenset({p})))
    return st.frozensets(st.sampled_from(props))


def traces(
    props: Sequence[str] = DEFAULT_PROPS,
    min_size: int = 1,
    max_size: int = 12,
    *,
    exclusive: bool = False,
) -> st.SearchStrategy[list[frozenset[str]]]:
    """Finite traces: lists of letters (frozensets of ``props``), non-empty by default."""
    return st.lists(letters(props, exclusive=exclusive), min_size=min_size, max_size=max_size)
