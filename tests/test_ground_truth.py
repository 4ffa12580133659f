"""The `known` reward read off the DFA, success and episode length."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rlaf_spec
from rlaf_learn.envs.registry import specs_dir
from rlaf_learn.tasks.ground_truth import (
    KnownReward,
    episode_outcome,
    event_props,
    known_reward,
    known_reward_table,
    success,
    true_return,
)

W = KnownReward()


def _spec(task: str) -> rlaf_spec.DFA:
    return rlaf_spec.load_spec(specs_dir() / f"{task}.ltl").dfa


def test_seq_events() -> None:
    dfa = rlaf_spec.compile("seq(a, b, c)")
    q0 = dfa.initial
    qa = dfa.step(q0, {"a"})
    assert known_reward(dfa, q0, {"a"}) == pytest.approx(W.subgoal + W.step)
    assert known_reward(dfa, q0, {"b"}) == pytest.approx(W.out_of_order + W.step)
    assert known_reward(dfa, q0, {"c"}) == pytest.approx(W.goal_otherwise + W.step)
    assert known_reward(dfa, q0, set()) == pytest.approx(W.step)
    assert known_reward(dfa, qa, {"a"}) == pytest.approx(W.out_of_order + W.step)
    qab = dfa.step(qa, {"b"})
    acc = dfa.step(qab, {"c"})
    assert acc in dfa.accepting
    assert known_reward(dfa, qab, {"c"}) == pytest.approx(W.goal + W.step)
    assert known_reward(dfa, acc, {"a"}) == pytest.approx(W.step)  # absorbing: step cost only


def test_event_props_of_shipped_specs() -> None:
    assert event_props(_spec("dungeon_quest")) == (
        frozenset({"key", "chest", "shield", "dragon"}), frozenset({"dragon"}))
    # table is an intermediate subgoal and the goal: a subgoal proposition, not a goal one
    assert event_props(_spec("iron_sword")) == (
        frozenset({"wood", "table", "stone", "iron"}), frozenset())
    assert event_props(_spec("blind_craftsman"))[1] == {"home"}
    assert event_props(_spec("warehouse_robotics"))[1] == {"dock"}
    assert event_props(_spec("building_bridge"))[1] == {"factory"}


def test_iron_sword_table_early_is_out_of_order() -> None:
    dfa = _spec("iron_sword")
    assert known_reward(dfa, dfa.initial, {"table"}) == pytest.approx(W.out_of_order + W.step)


def test_chest_before_key_is_ignored_by_the_spec() -> None:
    dfa = _spec("dungeon_quest")
    q = dfa.step(dfa.initial, {"chest"})
    assert q == dfa.initial
    assert known_reward(dfa, dfa.initial, {"chest"}) == pytest.approx(W.out_of_order + W.step)


def test_sinks_and_progress_from_any_spec() -> None:
    dfa = rlaf_spec.compile("seq(a, b) & G !c")
    # c leads to the rejecting sink: no progress, and c is no subgoal -> step cost only
    assert known_reward(dfa, dfa.initial, {"c"}) == pytest.approx(W.step)
    assert known_reward(dfa, dfa.initial, {"a"}) == pytest.approx(W.subgoal + W.step)


def test_table_matches_function_and_weights() -> None:
    dfa = _spec("dungeon_quest")
    letters = [frozenset(), *(frozenset({p}) for p in dfa.props)]
    w = KnownReward(subgoal=1.0, goal=2.0, out_of_order=-0.5, goal_otherwise=-0.7, step=0.0)
    table = known_reward_table(dfa, letters, w)
    assert table.shape == (dfa.states, len(letters))
    for q in range(dfa.states):
        for j, x in enumerate(letters):
            assert table[q, j] == known_reward(dfa, q, x, w)
    assert set(np.unique(table)) <= {0.0, 1.0, 2.0, -0.5, -0.7}


def test_outcome_cuts_at_acceptance() -> None:
    dfa = rlaf_spec.compile("seq(a, b)")
    trace = [set(), {"a"}, set(), {"b"}, {"a"}, set()]
    out = episode_outcome(dfa, trace)
    assert out.success and out.length == 3
    assert out.true_return == pytest.approx(3 + 9 - 0.3)
    assert success(dfa, trace)
    fail = episode_outcome(dfa, [set(), {"b"}, {"a"}])
    assert not fail.success and fail.length == 2
    assert fail.true_return == pytest.approx(-3 + 3 - 0.2)
    assert episode_outcome(dfa, [{"a"}]).length == 0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(["", "a", "b", "c"]), min_size=1, max_size=12))
def test_true_return_is_the_sum_of_table_lookups(word: list[str]) -> None:
    dfa = rlaf_spec.compile("seq(all(a, b), c)")
    letters = [frozenset(), frozenset({"a"}), frozenset({"b"}), frozenset({"c"})]
    table = known_reward_table(dfa, letters)
    trace = [frozenset({x}) if x else frozenset() for x in word]
    q = dfa.step(dfa.initial, trace[0])
    total = 0.0
    for x in trace[1:]:
        total += table[q, letters.index(x)]
        q = dfa.step(q, x)
    assert true_return(dfa, trace) == pytest.approx(total)
