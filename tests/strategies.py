"""Hypothesis strategies shared by the property tests: formulas, patterns, traces.

Formulas cover every AST node (constants, all operators, the ``seq``/``all``/
``repeat`` sugar) but stay small: depth at most ``max_depth`` (default 4),
patterns of one to three items, ``repeat`` counts 1..3, so that compiling a
drawn formula takes milliseconds. Pattern items follow the language's rule:
an event (a propositional formula) or a nested pattern.

Leaves come first in every ``one_of``, so Hypothesis shrinks towards atoms.
"""

from __future__ import annotations

import random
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
    is_pattern,
    is_propositional,
)

__all__ = ["DEFAULT_PROPS", "deep_formulas", "formulas", "letters", "patterns", "propositional",
           "traces"]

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


_CHAIN_UNARY = (Not, Next, WeakNext, Eventually, Always)
_CHAIN_BINARY = (And, Or, Implies, Iff, Until, Release, WeakUntil)


def deep_formulas(
    props: Sequence[str] = ("a", "b", "c"), max_chain: int = 2_000, max_repeat: int = 1_000
) -> st.SearchStrategy[Formula]:
    """Formulas of every construct nested up to ``max_chain`` deep, with big ``repeat`` counts.

    A small formula from :func:`formulas` is wrapped ``n`` times (``n`` drawn
    up to ``max_chain``): in a unary operator, in a binary one beside an
    atom, or, when it is an event or a pattern, in ``seq``/``all``/``repeat``
    (counts up to ``max_repeat``).  The wrapping is drawn from a seeded
    ``random.Random`` so that long chains stay cheap for Hypothesis.
    """
    def build(base: Formula, n: int, rnd: random.Random) -> Formula:
        f = base
        # Patterns only take events or patterns; track that cheaply as we go.
        itemable = is_propositional(f) or is_pattern(f)
        for _ in range(n):
            roll = rnd.random()
            atom = Atom(rnd.choice(props))
            if itemable and roll < 0.15:
                kind = rnd.randrange(3)
                if kind == 0:
                    f = Seq((f, atom) if rnd.random() < 0.5 else (atom, f))
                elif kind == 1:
                    f = AllOf((atom, f))
                else:
                    f = Repeat(rnd.randint(1, max_repeat) if rnd.random() < 0.2
                               else rnd.randint(1, 4), f)
                continue
            if roll < 0.6:
                op = rnd.choice(_CHAIN_UNARY)
                f = op(f)
                itemable = itemable and op is Not
            else:
                op2 = rnd.choice(_CHAIN_BINARY)
                f = op2(f, atom) if rnd.random() < 0.5 else op2(atom, f)
                itemable = itemable and op2 in _BOOLEAN_BINARY
        return f

    return st.builds(build, formulas(props, max_depth=3), st.integers(0, max_chain),
                     st.randoms(use_true_random=False))
