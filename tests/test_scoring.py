"""DFA scores of segments: the subtask score, transition values, one more subgoal always wins."""

from __future__ import annotations

import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rlaf_spec
from rlaf_learn.envs import GridWorld
from rlaf_learn.envs.layouts import Layout
from rlaf_learn.feedback.scoring import (
    ScoreWeights,
    combined_scores,
    reindex_labels,
    resolved_weights,
    score_tables,
    subtask_scores,
    transition_value_scores,
)
from rlaf_learn.feedback.trajectories import Segments, rollout_segments
from rlaf_learn.tasks.product import TabularProduct

SHIPPED = ("rlaf/IronSword-v0", "rlaf/DungeonQuest-v0", "rlaf/BuildingBridge-v0",
           "rlaf/BlindCraftsman-v0")


def _corridor() -> tuple[TabularProduct, dict[str, int]]:
    """A hand-made 2 x 5 grid and ``seq(wood, table) & G !stone``; the DFA states by name.

    ::

        w.@.t    cells 0..4  (start at 2)
        ..s..    cells 5..9  (stone at 7: stepping on it is the rejecting sink)
    """
    env = GridWorld("w.@.t\n..s..", task="iron_sword")
    dfa = rlaf_spec.compile("seq(wood, table) & G !stone", props=list(env.model.props),
                            exclusive=[env.model.props])
    start = dfa.initial
    wood = dfa.step(start, {"wood"})
    named = {"start": start, "wood": wood, "done": dfa.step(wood, {"table"}),
             "sink": dfa.step(start, {"stone"})}
    return TabularProduct(env.model, dfa), named


def _seg(p: TabularProduct, *steps: tuple[int, int]) -> Segments:
    """One segment through the given (cell, DFA state) pairs (actions are not read)."""
    cells, qs = zip(*steps, strict=True)
    return Segments.from_states(p, list(cells), list(qs), [0] * (len(steps) - 1))


def test_scores_on_a_hand_made_grid() -> None:
    # By hand: the largest finite grid distance is 5 (wood from cell 9, table from cell 5;
    # iron is absent), so cap = 6 and the automatic w_s = w_d * (cap + 1) = 7. Levels:
    # start 0, wood 1, done 2; the sink lies below any live level (0 - (2 - 0) - 1 = -3).
    p, q = _corridor()
    t = score_tables(p)
    assert score_tables(p) is t  # cached per product
    assert t.cap == 6.0
    assert resolved_weights(p, ScoreWeights()).w_s == 7.0
    assert [t.level[q[k]] for k in ("start", "wood", "done", "sink")] == [0, 1, 2, -3]
    assert t.subgoal_distance[q["start"]].tolist() == [0, 1, 2, 3, 4, 1, 2, 3, 4, 5]  # wood
    assert t.subgoal_distance[q["wood"]].tolist() == [4, 3, 2, 1, 0, 5, 4, 3, 2, 1]  # table
    assert (t.subgoal_distance[q["done"]] == 0).all() and (t.subgoal_distance[q["sink"]] == 6).all()

    def score(seg: Segments, **weights: float | bool) -> float:
        (out,) = subtask_scores(p, seg, ScoreWeights(**weights)).tolist()
        return out

    idle = _seg(p, (2, q["start"]), (2, q["start"]), (2, q["start"]))
    assert score(idle) == -2.0  # no progress, two cells from the wood
    got_wood = _seg(p, (2, q["start"]), (1, q["start"]), (0, q["wood"]))
    assert score(got_wood) == 7.0 - 4.0  # one subgoal, the table four cells away
    assert score(got_wood, w_s=3.0, w_d=2.0) == 3.0 - 8.0
    assert score(got_wood, w_d=0.5) == 0.5 * 7.0 - 0.5 * 4.0
    finish = _seg(p, (1, q["wood"]), (2, q["wood"]), (3, q["wood"]), (4, q["done"]))
    assert score(finish) == 7.0  # one subgoal within the segment, distance 0 when done
    assert score(finish, relative=False) == 14.0  # the absolute level is 2
    sunk = _seg(p, (2, q["start"]), (7, q["sink"]))
    assert score(sunk) == 7.0 * -3.0 - 6.0
    mid = _seg(p, (8, q["wood"]), (8, q["wood"]))  # a coverage start, mid-task, idling
    assert score(mid) == -2.0 and score(mid, relative=False) == 7.0 - 2.0


def _oracle_scores(p: TabularProduct, layout: Layout, seg: Segments,
                   bfs: Callable[[Layout, str], dict[tuple[int, int], int]],
                   w_d: float, relative: bool) -> list[float]:
    """The subtask score by DESIGN 5, from scratch: DFA distance to acceptance by a fixpoint
    over the letters, next subgoals as the propositions whose letter brings acceptance
    closer, grid distances by a BFS on the layout's text."""
    dfa = p.dfa
    letters = [frozenset(), *(frozenset({x}) for x in dfa.props)]  # exclusive props
    dist = {q: 0.0 if q in dfa.accepting else math.inf for q in range(dfa.states)}
    changed = True
    while changed:
        changed = False
        for q in range(dfa.states):
            best = min([dist[q], *(1 + dist[dfa.step(q, x)] for x in letters)])
            changed, dist[q] = changed or best < dist[q], best
    live = [dfa_d for dfa_d in dist.values() if dfa_d < math.inf]
    lo, hi = dist[dfa.initial] - max(live), dist[dfa.initial] - min(live)

    def level(q: int) -> float:
        return dist[dfa.initial] - dist[q] if dist[q] < math.inf else lo - (hi - lo) - 1

    grid = {x: bfs(layout, x) for x in dfa.props}
    cap = max(d for g in grid.values() for d in g.values()) + 1.0
    w_s = w_d * (cap + 1.0)
    out = []
    for i in range(seg.n):
        q, cell = int(seg.dfa_states[i, -1]), divmod(int(seg.states[i, -1]), layout.width)
        if q in dfa.accepting:
            d = 0.0
        elif dist[q] == math.inf:
            d = cap
        else:
            nxt = [x for x in dfa.props if dist[dfa.step(q, {x})] < dist[q]]
            d = min([cap, *(grid[x].get(cell, math.inf) for x in nxt)])
        n_s = level(q) - (level(int(seg.dfa_states[i, 0])) if relative else 0.0)
        out.append(w_s * n_s - w_d * d)
    return out


@settings(max_examples=12, deadline=None)
@given(env=st.sampled_from(SHIPPED), seed=st.integers(0, 2**32 - 1),
       w_d=st.sampled_from([0.5, 1.0, 3.0]), relative=st.booleans())
def test_scores_agree_with_a_from_scratch_oracle(
        tabular: Callable[[str], TabularProduct],
        layout_bfs: Callable[[Layout, str], dict[tuple[int, int], int]],
        env: str, seed: int, w_d: float, relative: bool) -> None:
    p = tabular(env)
    layout = gym.make(env).unwrapped.layout
    seg = rollout_segments(p, 150, 30, np.random.default_rng(seed))
    want = _oracle_scores(p, layout, seg, layout_bfs, w_d, relative)
    got = subtask_scores(p, seg, ScoreWeights(w_d=w_d, relative=relative))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(env=st.sampled_from(SHIPPED[:2]), seed=st.integers(0, 2**32 - 1),
       w_d=st.floats(0.01, 100.0), relative=st.booleans(), coverage=st.booleans())
def test_one_more_subgoal_always_wins(tabular: Callable[[str], TabularProduct], env: str,
                                      seed: int, w_d: float, relative: bool,
                                      coverage: bool) -> None:
    p = tabular(env)
    seg = rollout_segments(p, 400, 30, np.random.default_rng(seed), coverage=coverage)
    weights = ScoreWeights(w_d=w_d, relative=relative)
    scores = subtask_scores(p, seg, weights)
    level = score_tables(p).level
    reached = level[seg.dfa_states[:, -1]]
    if relative:
        reached = reached - level[seg.dfa_states[:, 0]]
    levels = np.unique(reached)
    for lo, hi in zip(levels[:-1], levels[1:], strict=True):
        # Any segment at a higher progress scores above any at a lower one.
        assert scores[reached == hi].min() > scores[reached == lo].max()
    # ...and even the worst distance cannot undo one subgoal.
    tables = score_tables(p)
    w = resolved_weights(p, weights)
    assert w.w_s is not None and w.w_s > w.w_d * tables.subgoal_distance.max()


def test_a_sink_is_worse_than_any_live_end(iron: TabularProduct) -> None:
    dfa = rlaf_spec.compile("seq(wood, table) & G !stone", props=list(iron.model.props))
    p = TabularProduct(iron.model, dfa)
    t = score_tables(p)
    assert p.sink.any() and np.isfinite(t.level).all()
    assert (t.subgoal_distance[p.sink] == t.cap).all()
    seg = rollout_segments(p, 2000, 30, np.random.default_rng(0))
    scores = subtask_scores(p, seg)
    sunk = p.sink[seg.dfa_states[:, -1]]
    assert sunk.any() and (~sunk).any()
    assert scores[sunk].max() < scores[~sunk].min()


def test_transition_values_sum_q_dfa_over_the_steps(iron: TabularProduct) -> None:
    p = iron
    seg = rollout_segments(p, 50, 20, np.random.default_rng(1))
    q_dfa = np.random.default_rng(2).normal(size=(p.n_dfa_states, len(p.model.label_sets)))
    got = transition_value_scores(q_dfa, seg, p)
    want = [sum(q_dfa[seg.dfa_states[i, t], seg.label_ids[i, t + 1]] for t in range(seg.length))
            for i in range(seg.n)]
    assert np.allclose(got, want)
    # With the known reward as Q_dfa, the score is the known return of the segment.
    out_rewards = np.zeros(seg.n)
    for t in range(seg.length):
        out_rewards += p.step(seg.states[:, t], seg.dfa_states[:, t], seg.actions[:, t]).rewards
    assert np.allclose(transition_value_scores(p.reward, seg), out_rewards)
    absolute = ScoreWeights(w_q=0.5, relative=False)  # relative: tests/test_transfer.py
    combined = combined_scores(p, seg, q_dfa, absolute)
    assert np.allclose(combined, subtask_scores(p, seg, absolute) + 0.5 * got)
    with pytest.raises(ValueError, match="label_sets"):
        transition_value_scores(q_dfa[:, :-1], seg, p)


def test_reindex_labels_moves_columns_by_label_set(
        iron: TabularProduct, tabular: Callable[[str], TabularProduct]) -> None:
    student = tabular("rlaf/IronSwordStudent-v0")
    teacher_labels = iron.model.label_sets
    q_dfa = np.random.default_rng(3).normal(size=(iron.n_dfa_states, len(teacher_labels)))
    moved = reindex_labels(q_dfa, teacher_labels, student.model.label_sets)
    for j, lab in enumerate(student.model.label_sets):
        assert np.array_equal(moved[:, j], q_dfa[:, teacher_labels.index(lab)])
    seg = rollout_segments(student, 20, 10, np.random.default_rng(4))
    assert transition_value_scores(moved, seg, student).shape == (20,)
    extra = reindex_labels(q_dfa, teacher_labels[:-1], teacher_labels, fill=-1.0)
    assert (extra[:, -1] == -1.0).all()
