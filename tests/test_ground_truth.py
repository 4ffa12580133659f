"""The `known` reward read off the DFA, success and episode length."""

from __future__ import annotations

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


def test_table_of_dungeon_quest_by_hand() -> None:
    # The DFA states named by a word that reaches them; rewards written out from the
    # table in the module docstring (chest before the key: an out-of-order subgoal;
    # the dragon is the goal proposition, so seen early it costs goal_otherwise).
    dfa = _spec("dungeon_quest")

    def at(*word: str) -> int:
        q = dfa.initial
        for p in word:
            q = dfa.step(q, {p})
        return q

    w = KnownReward(subgoal=1.0, goal=2.0, out_of_order=-0.5, goal_otherwise=-0.7, step=-0.25)
    letters = [frozenset(), frozenset({"key"}), frozenset({"chest"}), frozenset({"shield"}),
               frozenset({"dragon"})]
    by_hand = {  # state: reward of (nothing, key, chest, shield, dragon), before the step cost
        at(): [0, 1, -0.5, 1, -0.7],
        at("shield"): [0, 1, -0.5, -0.5, -0.7],
        at("key"): [0, -0.5, 1, 1, -0.7],
        at("key", "shield"): [0, -0.5, 1, -0.5, -0.7],
        at("key", "chest"): [0, -0.5, -0.5, 1, -0.7],
        at("key", "chest", "shield"): [0, -0.5, -0.5, -0.5, 2],
        at("key", "chest", "shield", "dragon"): [0, 0, 0, 0, 0],  # accepting: absorbing
    }
    assert len(by_hand) == dfa.states == 7
    table = known_reward_table(dfa, letters, w)
    assert table.shape == (dfa.states, len(letters))
    for q, row in by_hand.items():
        want = [r + w.step for r in row]
        assert table[q].tolist() == pytest.approx(want), q
        assert [known_reward(dfa, q, x, w) for x in letters] == pytest.approx(want), q


def _ab_then_c() -> rlaf_spec.DFA:
    # Exclusive, as in every shipped spec: with a and b in one letter possible, seeing a
    # alone would bring acceptance no closer (DFA distance), so it would be no subgoal.
    return rlaf_spec.compile("seq(all(a, b), c)", exclusive=[["a", "b", "c"]])


# seq(all(a, b), c): the first letter is read at reset without reward.
HAND_TRACES = [
    (["", "a", "b", "c"], 2.9 + 2.9 + 8.9),
    # a again is out of order, c before a and b is the goal too early; after c, step costs
    (["a", "a", "c", "b", "", "c", "a"], -1.1 - 3.1 + 2.9 - 0.1 + 8.9 - 0.1),
    (["b", "c", "c", "a", "c", "a", "b"], -3.1 - 3.1 + 2.9 + 8.9 - 0.1 - 0.1),
    (["", "", "b", "b"], -0.1 + 2.9 - 1.1),
    (["c"], 0.0),
    ([], 0.0),
]


@pytest.mark.parametrize(("word", "expected"), HAND_TRACES)
def test_true_return_of_hand_traces(word: list[str], expected: float) -> None:
    dfa = _ab_then_c()
    trace = [frozenset(x) for x in word]
    assert true_return(dfa, trace) == pytest.approx(expected)


def _events(word: list[str]) -> dict[str, int]:
    """Count the events of seq(all(a, b), c) on a trace, read off the formula, not the DFA."""
    seen = set(word[0]) if word else set()
    done = False
    count = {"subgoal": 0, "goal": 0, "out_of_order": 0, "goal_otherwise": 0, "step": 0}
    for x in word[1:]:
        count["step"] += 1
        if done:
            continue
        if x == "c" and {"a", "b"} <= seen:
            count["goal"] += 1
            done = True
        elif x == "c":
            count["goal_otherwise"] += 1
        elif x in seen:
            count["out_of_order"] += 1
        elif x:
            count["subgoal"] += 1
        seen |= set(x)
    return count


@settings(max_examples=60, deadline=None)
@given(word=st.lists(st.sampled_from(["", "a", "b", "c"]), max_size=12),
       event=st.sampled_from(["subgoal", "goal", "out_of_order", "goal_otherwise", "step"]))
def test_true_return_counts_each_event(word: list[str], event: str) -> None:
    # One weight 1, the others 0: the return is the number of times that event occurs.
    dfa = _ab_then_c()
    zero = dict.fromkeys(("subgoal", "goal", "out_of_order", "goal_otherwise", "step"), 0.0)
    w = KnownReward(**{**zero, event: 1.0})
    trace = [frozenset({x}) if x else frozenset() for x in word]
    assert true_return(dfa, trace, w) == _events(word)[event]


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
