"""DFA scores of segments: the subtask score, transition values, one more subgoal always wins."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rlaf_spec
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
from rlaf_spec.analysis import next_subgoals, progress_level
from rlaf_spec.errors import RlafError

PRODUCTS = {env: TabularProduct.from_env(env)
            for env in ("rlaf/IronSword-v0", "rlaf/DungeonQuest-v0")}
IRON = PRODUCTS["rlaf/IronSword-v0"]


def _stay(p: TabularProduct, s: int, q: int, length: int = 3) -> Segments:
    """A segment that bumps into nothing: it is built by hand, not stepped."""
    return Segments.from_states(p, np.full(length + 1, s), np.full(length + 1, q),
                                np.zeros(length, dtype=np.int64))


def test_tables_match_the_analysis() -> None:
    for p in PRODUCTS.values():
        t = score_tables(p)
        assert score_tables(p) is t  # cached per product
        assert t.cap == max(d[np.isfinite(d)].max() for d in p.model.distances.values()) + 1
        for q in range(p.n_dfa_states):
            assert t.level[q] == progress_level(p.dfa, q)
            if p.accepting[q]:
                assert (t.subgoal_distance[q] == 0).all()
                continue
            near = np.min([p.model.distances[g] for g in next_subgoals(p.dfa, q)], axis=0)
            assert np.array_equal(t.subgoal_distance[q], np.minimum(near, t.cap))


def test_hand_built_scores() -> None:
    p, t = IRON, score_tables(IRON)
    w = resolved_weights(p, ScoreWeights())
    assert w.w_s == t.cap + 1 == 10.0
    s = int(p.model.valid_states[3])
    # No progress within the segment: minus the distance to the next subgoal.
    idle = subtask_scores(p, _stay(p, s, 2))
    assert idle.tolist() == [-t.subgoal_distance[2, s]]
    # From level 2 to level 4: two subgoals, whatever the absolute level.
    up = Segments.from_states(p, [s, s], [2, 4], [0])
    assert subtask_scores(p, up).tolist() == [2 * w.w_s - t.subgoal_distance[4, s]]
    absolute = subtask_scores(p, up, ScoreWeights(relative=False))
    assert absolute.tolist() == [4 * w.w_s - t.subgoal_distance[4, s]]
    # Accepting: distance 0.
    acc = int(np.flatnonzero(p.accepting)[0])
    done = Segments.from_states(p, [s, s], [5, acc], [0])
    assert subtask_scores(p, done, ScoreWeights(w_s=3.0, w_d=2.0)).tolist() == [3.0]


@settings(max_examples=25, deadline=None)
@given(env=st.sampled_from(sorted(PRODUCTS)), seed=st.integers(0, 2**32 - 1),
       w_d=st.floats(0.01, 100.0), relative=st.booleans(), coverage=st.booleans())
def test_one_more_subgoal_always_wins(env: str, seed: int, w_d: float, relative: bool,
                                      coverage: bool) -> None:
    p = PRODUCTS[env]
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


def test_a_sink_is_worse_than_any_live_end() -> None:
    dfa = rlaf_spec.compile("seq(wood, table) & G !stone", props=list(IRON.model.props))
    p = TabularProduct(IRON.model, dfa)
    t = score_tables(p)
    assert p.sink.any() and np.isfinite(t.level).all()
    assert (t.subgoal_distance[p.sink] == t.cap).all()
    seg = rollout_segments(p, 2000, 30, np.random.default_rng(0))
    scores = subtask_scores(p, seg)
    sunk = p.sink[seg.dfa_states[:, -1]]
    assert sunk.any() and (~sunk).any()
    assert scores[sunk].max() < scores[~sunk].min()


def test_transition_values_sum_q_dfa_over_the_steps() -> None:
    p = IRON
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
    combined = combined_scores(p, seg, q_dfa, ScoreWeights(w_q=0.5))
    assert np.allclose(combined, subtask_scores(p, seg) + 0.5 * got)
    with pytest.raises(RlafError, match="label_sets"):
        transition_value_scores(q_dfa[:, :-1], seg, p)


def test_reindex_labels_moves_columns_by_label_set() -> None:
    student = TabularProduct.from_env("rlaf/IronSwordStudent-v0")
    teacher_labels = IRON.model.label_sets
    q_dfa = np.random.default_rng(3).normal(size=(IRON.n_dfa_states, len(teacher_labels)))
    moved = reindex_labels(q_dfa, teacher_labels, student.model.label_sets)
    for j, lab in enumerate(student.model.label_sets):
        assert np.array_equal(moved[:, j], q_dfa[:, teacher_labels.index(lab)])
    seg = rollout_segments(student, 20, 10, np.random.default_rng(4))
    assert transition_value_scores(moved, seg, student).shape == (20,)
    extra = reindex_labels(q_dfa, teacher_labels[:-1], teacher_labels, fill=-1.0)
    assert (extra[:, -1] == -1.0).all()
