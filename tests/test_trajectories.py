"""Segments of the tabular product: shapes, dynamics, coverage, absorbing acceptance, policies."""

from __future__ import annotations

import numpy as np
import pytest

import rlaf_spec
from rlaf_learn.feedback.trajectories import Segments, concat, rollout_segments
from rlaf_learn.tasks.product import TabularProduct


def _check_dynamics(p: TabularProduct, seg: Segments) -> None:
    s, q, a = seg.states, seg.dfa_states, seg.actions
    assert np.array_equal(s[:, 1:], p.env_next[s[:, :-1], a])
    assert np.array_equal(seg.label_ids, p.label_ids[s])
    stepped = p.delta[q[:, :-1], seg.label_ids[:, 1:]]
    assert np.array_equal(q[:, 1:], np.where(p.done[q[:, :-1]], q[:, :-1], stepped))


def test_shapes_dtypes_and_dynamics(iron: TabularProduct) -> None:
    seg = rollout_segments(iron, 50, 12, np.random.default_rng(1))
    assert (seg.n, seg.length, len(seg)) == (50, 12, 50)
    assert seg.states.shape == seg.dfa_states.shape == seg.label_ids.shape == (50, 13)
    assert seg.actions.shape == (50, 12)
    for arr in (seg.states, seg.dfa_states, seg.actions, seg.label_ids):
        assert arr.dtype == np.int64
    _check_dynamics(iron, seg)


def test_coverage_starts_live_and_spread(iron: TabularProduct) -> None:
    seg = rollout_segments(iron, 2000, 1, np.random.default_rng(2))
    q0, s0 = seg.dfa_states[:, 0], seg.states[:, 0]
    assert not iron.done[q0].any()
    assert set(q0.tolist()) == set(np.flatnonzero(~iron.done).tolist())
    assert set(s0.tolist()) == set(iron.model.valid_states.tolist())


def test_start_state_rollouts(iron: TabularProduct) -> None:
    seg = rollout_segments(iron, 5, 4, np.random.default_rng(3), coverage=False)
    assert (seg.states[:, 0] == iron.initial[0]).all()
    assert (seg.dfa_states[:, 0] == iron.initial[1]).all()


def test_acceptance_is_absorbing_and_the_segment_goes_on(iron: TabularProduct) -> None:
    # `F(wood & last)` accepts on a wood tile and leaves acceptance when the
    # agent steps off it; segments must stay accepting and keep moving.
    dfa = rlaf_spec.compile("F(wood & last)", props=list(iron.model.props))
    p = TabularProduct(iron.model, dfa)
    (accepting,) = dfa.accepting
    assert p.delta[accepting, 0] != accepting  # the DFA itself leaves acceptance
    seg = rollout_segments(p, 400, 40, np.random.default_rng(4))
    _check_dynamics(p, seg)
    acc = p.accepting[seg.dfa_states]
    reached = acc.any(axis=1)
    assert reached.any()
    first = acc.argmax(axis=1)
    for i in np.flatnonzero(reached):
        assert acc[i, first[i]:].all()  # never leaves acceptance
    # ...while the env moves on (some accepted segments leave the wood tile).
    wood = np.array([("wood" in ls) for ls in p.model.label_sets])
    assert (~wood[seg.label_ids[reached, -1]]).any()


def test_greedy_policy_and_epsilon(iron: TabularProduct) -> None:
    rng = np.random.default_rng(5)
    q = np.zeros((iron.n_env_states, iron.n_dfa_states, iron.n_actions))
    q[..., 2] = 1.0
    greedy = rollout_segments(iron, 100, 5, rng, policy=q)
    assert (greedy.actions == 2).all()
    explore = rollout_segments(iron, 400, 5, rng, policy=q, epsilon=1.0)
    assert set(np.unique(explore.actions).tolist()) == {0, 1, 2, 3}
    # An all-zero Q breaks ties at random instead of always taking action 0.
    ties = rollout_segments(iron, 400, 5, rng, policy=np.zeros_like(q))
    assert set(np.unique(ties.actions).tolist()) == {0, 1, 2, 3}


def test_bad_arguments(iron: TabularProduct) -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="expected Q"):
        rollout_segments(iron, 3, 3, rng, policy=np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="epsilon"):
        rollout_segments(iron, 3, 3, rng, epsilon=1.5)
    with pytest.raises(ValueError, match="length"):
        rollout_segments(iron, 3, 0, rng)


def test_seeded_rollouts_repeat(iron: TabularProduct) -> None:
    a = rollout_segments(iron, 20, 10, np.random.default_rng(7))
    b = rollout_segments(iron, 20, 10, np.random.default_rng(7))
    assert np.array_equal(a.states, b.states) and np.array_equal(a.actions, b.actions)


def test_flat_sa_indexes_the_raveled_table(iron: TabularProduct) -> None:
    seg = rollout_segments(iron, 30, 8, np.random.default_rng(8))
    table = np.random.default_rng(9).normal(
        size=(iron.n_env_states, iron.n_dfa_states, iron.n_actions))
    flat = seg.flat_sa(iron)
    assert flat.shape == (30, 8) and flat.dtype == np.int64
    direct = table[seg.states[:, :-1], seg.dfa_states[:, :-1], seg.actions]
    assert np.array_equal(table.ravel()[flat], direct)


def test_concat_index_and_from_states(iron: TabularProduct) -> None:
    rng = np.random.default_rng(10)
    a, b = rollout_segments(iron, 3, 6, rng), rollout_segments(iron, 2, 6, rng)
    ab = concat(a, b)
    assert ab.n == 5 and np.array_equal(ab.states[3:], b.states)
    assert ab[4].n == 1 and np.array_equal(ab[4].actions, b.actions[1:])
    assert ab[-1].n == 1 and np.array_equal(ab[-1].states, b.states[1:])
    assert ab[np.array([0, 3])].n == 2
    with pytest.raises(ValueError, match="lengths"):
        concat(a, rollout_segments(iron, 2, 5, rng))
    row = Segments.from_states(iron, a.states[0], a.dfa_states[0], a.actions[0])
    assert row.n == 1 and np.array_equal(row.label_ids, a.label_ids[:1])
    with pytest.raises(ValueError, match="shape"):
        Segments(a.states, a.dfa_states, a.actions[:, :-1], a.label_ids)
