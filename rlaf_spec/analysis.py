"""Analysis of a DFA's graph with networkx: distances, sinks, subgoals.

These are the quantities the learning side reads off the automaton (DESIGN
3): the shortest distance from each state to acceptance, the rejecting sinks
(states that can never accept), and the subgoal structure.  For a state q,
the *progress edges* lead to a state strictly closer to acceptance; the
propositions that appear positively in their guards are q's *next
subgoals*; the *progress level* of q is ``dist(initial) - dist(q)``.

Plain functions taking the DFA first.

>>> from rlaf_spec import compile
>>> dfa = compile("seq(a, b, c)")
>>> distances(dfa)
{0: 3, 1: 2, 2: 1, 3: 0}
>>> next_subgoals(dfa, 1)
frozenset({'b'})
>>> [progress_level(dfa, q) for q in range(dfa.states)]
[0, 1, 2, 3]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import networkx as nx

from rlaf_spec.dfa import DFA

__all__ = [
    "to_graph", "distances", "reachable", "coreachable", "rejecting_sinks",
    "progress_edges", "next_subgoals", "progress_level", "potentials", "subgoal_order",
    "SubgoalStep",
]


def to_graph(dfa: DFA, guards: bool = True) -> nx.DiGraph:
    """The state graph: nodes are states (``accepting`` attribute), edges carry ``guard``.

    With ``guards=False`` the edges carry no guard, and building the graph
    costs no guard printing (what the distances need).
    """
    g = nx.DiGraph()
    for q in range(dfa.states):
        g.add_node(q, accepting=q in dfa.accepting, initial=q == dfa.initial)
    if guards:
        for t in dfa.iter_transitions():
            g.add_edge(t.src, t.dst, guard=t.guard)
    else:
        for q in range(dfa.states):
            g.add_edges_from((q, d) for d in dfa.successor_states(q))
    return g


@lru_cache(maxsize=16)
def _graph(dfa: DFA) -> nx.DiGraph:
    # Memoised by the function, keyed by the immutable DFA (never stored in it).
    return to_graph(dfa, guards=False)


@lru_cache(maxsize=16)
def _distances(dfa: DFA) -> dict[int, float]:
    rev = _graph(dfa).reverse(copy=False)
    found: dict[int, int] = {}
    if dfa.accepting:
        found = nx.multi_source_dijkstra_path_length(rev, set(dfa.accepting), weight=None)
    return {q: found.get(q, math.inf) for q in range(dfa.states)}


def distances(dfa: DFA) -> dict[int, float]:
    """Fewest letters from each state to an accepting state (``math.inf`` if none).

    Accepting states are at distance 0.
    """
    return dict(_distances(dfa))


def reachable(dfa: DFA) -> frozenset[int]:
    """States reachable from the initial state (all of them, for a minimal DFA)."""
    return frozenset(nx.descendants(_graph(dfa), dfa.initial) | {dfa.initial})


def coreachable(dfa: DFA) -> frozenset[int]:
    """States from which some accepting state can be reached."""
    return frozenset(q for q, d in _distances(dfa).items() if d < math.inf)


def rejecting_sinks(dfa: DFA) -> frozenset[int]:
    """States that can never accept, whatever comes next."""
    return frozenset(q for q, d in _distances(dfa).items() if d == math.inf)


def progress_edges(dfa: DFA, q: int) -> list[tuple[int, str]]:
    """Edges ``(dst, guard)`` out of ``q`` to a state strictly closer to acceptance."""
    dist = _distances(dfa)
    return [(d, g) for d, g in sorted(dfa.successors(q).items()) if dist[d] < dist[q]]


def next_subgoals(dfa: DFA, q: int) -> frozenset[str]:
    """Propositions that appear positively in the guards of ``q``'s progress edges."""
    out: set[str] = set()
    for dst, _ in progress_edges(dfa, q):
        for cube in dfa.guard_letters(q, dst):
            out.update(p for p, value in cube.items() if value)
    return frozenset(out)


def progress_level(dfa: DFA, q: int) -> float:
    """``dist(initial) - dist(q)``: subgoals achieved; ``-inf`` for rejecting sinks."""
    dist = _distances(dfa)
    if dist[q] == math.inf:
        return -math.inf
    return dist[dfa.initial] - dist[q]


def potentials(dfa: DFA) -> dict[int, float]:
    """LPOPL-style potentials: minus the distance to acceptance."""
    return {q: -d for q, d in _distances(dfa).items()}


@dataclass(frozen=True)
class SubgoalStep:
    """One level of the subgoal order: states at this distance and what advances them."""

    distance: int
    states: tuple[int, ...]
    subgoals: frozenset[str]


def subgoal_order(dfa: DFA) -> list[SubgoalStep]:
    """States grouped by distance to acceptance, farthest first, with their next subgoals.

    Read top to bottom it is the task's plan: what to achieve first, then next.
    Rejecting sinks and accepting states are left out.
    """
    by_dist: dict[int, list[int]] = {}
    for q, d in _distances(dfa).items():
        if 0 < d < math.inf:
            by_dist.setdefault(int(d), []).append(q)
    return [SubgoalStep(d, tuple(sorted(qs)),
                        frozenset().union(*(next_subgoals(dfa, q) for q in qs)))
            for d, qs in sorted(by_dist.items(), reverse=True)]
