"""Reference semantics: a direct evaluator of LTLf on finite traces.

This is the test oracle for the compiler, so it follows the definitions of
DESIGN 2.1/2.2 word for word and makes no attempt to be fast.  A trace is a
non-empty sequence of letters; a letter is a collection of the atoms that are
true at that position.

>>> from rlaf_spec.parser import parse
>>> holds(parse("seq(a, b)"), [{"a"}, set(), {"b"}])
True
>>> holds(parse("seq(a, b)"), [{"a", "b"}])
False
>>> holds(parse("X a"), [{"a"}])
False
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Sequence
from functools import cache

from rlaf_spec.errors import RlafError
from rlaf_spec.formula import (
    AllOf,
    Always,
    And,
    Atom,
    Eventually,
    FalseF,
    Formula,
    Iff,
    Implies,
    Last,
    Next,
    Not,
    Or,
    Release,
    Repeat,
    Seq,
    TrueF,
    Until,
    WeakNext,
    WeakUntil,
)

__all__ = ["holds", "completions"]


def holds(formula: Formula, trace: Sequence[Collection[str]], position: int = 0) -> bool:
    """Whether ``formula`` holds at ``position`` of the non-empty ``trace``."""
    if len(trace) == 0:
        raise RlafError("LTLf is evaluated on non-empty traces; got an empty trace")
    return _Evaluator(trace).holds(formula, position)


def completions(pattern: Formula, trace: Sequence[Collection[str]], start: int) -> frozenset[int]:
    """Positions at which ``pattern`` started at ``start`` completes (DESIGN 2.2)."""
    return _Evaluator(trace).completes(pattern, start)


class _Evaluator:
    def __init__(self, trace: Sequence[Collection[str]]) -> None:
        self.trace = [frozenset(letter) for letter in trace]
        self.n = len(self.trace)
        self.holds = cache(self._holds)
        self.completes = cache(self._completes)

    def _holds(self, f: Formula, i: int) -> bool:
        n, h = self.n, self.holds
        match f:
            case Atom(name):
                return name in self.trace[i]
            case TrueF():
                return True
            case FalseF():
                return False
            case Last():
                return i == n - 1
            case Not(g):
                return not h(g, i)
            case And(a, b):
                return h(a, i) and h(b, i)
            case Or(a, b):
                return h(a, i) or h(b, i)
            case Implies(a, b):
                return (not h(a, i)) or h(b, i)
            case Iff(a, b):
                return h(a, i) == h(b, i)
            case Next(g):
                return i + 1 < n and h(g, i + 1)
            case WeakNext(g):
                return i + 1 >= n or h(g, i + 1)
            case Eventually(g):
                return any(h(g, j) for j in range(i, n))
            case Always(g):
                return all(h(g, j) for j in range(i, n))
            case Until(a, b):
                return any(h(b, j) and all(h(a, k) for k in range(i, j)) for j in range(i, n))
            case Release(a, b):
                return all(h(b, j) or any(h(a, k) for k in range(i, j)) for j in range(i, n))
            case WeakUntil(a, b):
                return h(Until(a, b), i) or h(Always(a), i)
            case Seq() | AllOf() | Repeat():
                return bool(self.completes(f, i))
        raise TypeError(f"not a formula: {f!r}")

    def _completes(self, p: Formula, i: int) -> frozenset[int]:
        match p:
            case Seq(items):
                ends = {i - 1}  # "the previous item completed just before i"
                for item in items:
                    ends = {e for prev in ends for e in self.completes(item, prev + 1)}
                return frozenset(ends)
            case AllOf(items):
                sets = [self.completes(item, i) for item in items]
                return frozenset(max(choice) for choice in itertools.product(*sets))
            case Repeat():
                return self.completes(p.expanded, i)
        # An event: completes wherever it holds, from i on.
        return frozenset(e for e in range(i, self.n) if self.holds(p, e))
