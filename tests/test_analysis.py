"""DFA analysis: distances, sinks, subgoals, progress levels, potentials."""

from __future__ import annotations

import math
from pathlib import Path

from hypothesis import given, settings

from rlaf_spec import analysis as A
from rlaf_spec import compile, load_spec
from rlaf_spec.semantics import holds
from tests.strategies import formulas

SPECS = Path(__file__).parent.parent / "specs"


def test_distances_and_levels_on_a_sequence():
    dfa = compile("seq(a, b, c)")
    assert A.distances(dfa) == {0: 3, 1: 2, 2: 1, 3: 0}
    assert [A.progress_level(dfa, q) for q in range(4)] == [0, 1, 2, 3]
    assert A.potentials(dfa) == {0: -3, 1: -2, 2: -1, 3: 0}
    assert A.rejecting_sinks(dfa) == frozenset()
    assert [A.next_subgoals(dfa, q) for q in range(3)] == [{"a"}, {"b"}, {"c"}]


def test_rejecting_sink_is_found_and_infinitely_far():
    dfa = compile("!b U a")  # a `b` before any `a` fails for good
    sinks = A.rejecting_sinks(dfa)
    assert len(sinks) == 1
    (sink,) = sinks
    assert A.distances(dfa)[sink] == math.inf
    assert A.progress_level(dfa, sink) == -math.inf
    assert sink not in A.coreachable(dfa)
    assert A.reachable(dfa) == frozenset(range(dfa.states))


def test_dungeon_quest_subgoal_order():
    dfa = load_spec(SPECS / "dungeon_quest.ltl").dfa
    order = A.subgoal_order(dfa)
    assert [s.distance for s in order] == [4, 3, 2, 1]
    assert order[0].subgoals == {"key", "shield"}
    assert order[-1].subgoals == {"dragon"}
    # The chest is a subgoal only once the key is held.
    assert "chest" not in A.next_subgoals(dfa, dfa.initial)


@settings(max_examples=150, deadline=None)
@given(formulas(props=("a", "b", "c"), max_depth=3))
def test_distance_is_the_shortest_accepted_continuation(f):
    """dist(q) == length of the shortest word leading from q to acceptance (BFS over letters)."""
    dfa = compile(f, props=("a", "b", "c"))
    dist = A.distances(dfa)
    for q in range(dfa.states):
        succ = dfa.successors(q)
        if q in dfa.accepting:
            assert dist[q] == 0
        elif dist[q] < math.inf:
            assert dist[q] == 1 + min(dist[d] for d in succ)
            # A progress edge exists exactly when acceptance is reachable.
            assert A.progress_edges(dfa, q)
        else:
            assert all(dist[d] == math.inf for d in succ)
    # A shortest accepted trace exists iff the initial distance is finite.
    if dist[dfa.initial] == math.inf:
        assert not any(holds(f, [frozenset()] * n) for n in range(1, 4)) or dfa.accepting
