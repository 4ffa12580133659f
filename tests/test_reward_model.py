"""The table reward model: losses, training on real envs, export, continuing, clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from rlaf_learn.feedback.preferences import preferences
from rlaf_learn.feedback.reward_model import (
    RewardConfig,
    RewardFit,
    TableReward,
    bt_loss,
    export_table,
    hinge_loss,
    learn_reward,
    preference_accuracy,
    segment_returns,
    train_reward,
)
from rlaf_learn.feedback.scoring import subtask_scores
from rlaf_learn.feedback.trajectories import Segments, rollout_segments
from rlaf_learn.tasks.product import TabularProduct
from rlaf_learn.tasks.solve import optimal_plan
from rlaf_spec.errors import RlafError

IRON = TabularProduct.from_env("rlaf/IronSword-v0")

LABELS = st.sampled_from([0.0, 0.5, 1.0])
RETURNS = st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), LABELS),
                   min_size=1, max_size=30)


@pytest.fixture(scope="module")
def trained() -> tuple[RewardFit, Segments]:
    """The static variant's reward stage as the prototype ran it: 3000 coverage segments."""
    fit, seg, _ = learn_reward(IRON, np.random.default_rng(0), n_segments=3000, length=30)
    return fit, seg


def _tensors(rows: list[tuple[float, float, float]]) -> tuple[torch.Tensor, ...]:
    r1, r2, label = (torch.tensor(c, dtype=torch.float64) for c in zip(*rows, strict=True))
    return r1, r2, label


@settings(max_examples=300, deadline=None)
@given(rows=RETURNS, margin=st.floats(0.0, 5.0))
def test_hinge_is_zero_exactly_when_every_strict_pair_is_separated(
        rows: list[tuple[float, float, float]], margin: float) -> None:
    r1, r2, label = _tensors(rows)
    loss = float(hinge_loss(r1, r2, label, margin))
    strict = label != 0.5
    gap = torch.where(label == 1.0, r1 - r2, r2 - r1)[strict]
    assert loss >= 0.0
    assert (loss == 0.0) == bool((gap >= margin).all())
    # Ties are excluded: their returns do not matter.
    moved = torch.where(strict, r1, r1 + 17.0)
    assert float(hinge_loss(moved, r2, label, margin)) == loss
    if strict.any():
        assert math.isclose(loss, float(torch.relu(margin - gap).mean()), abs_tol=1e-12)


def test_bradley_terry_keeps_ties_at_one_half() -> None:
    zero = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    tie = torch.full((3,), 0.5, dtype=torch.float64)
    loss = bt_loss(zero, torch.zeros(3, dtype=torch.float64), tie)
    assert math.isclose(loss.item(), math.log(2.0))
    (grad,) = torch.autograd.grad(loss, zero)
    assert torch.allclose(grad, torch.zeros(3, dtype=torch.float64))  # equal returns fit a tie
    gaps = torch.tensor([-2.0, 0.0, 2.0], dtype=torch.float64)
    one = torch.ones(1, dtype=torch.float64)
    strict = [float(bt_loss(g.view(1), torch.zeros(1, dtype=torch.float64), one)) for g in gaps]
    assert strict[0] > strict[1] > strict[2]  # the preferred side should be higher
    tied = [float(bt_loss(g.view(1), torch.zeros(1, dtype=torch.float64), 0.5 * one))
            for g in gaps]
    assert tied[1] < tied[0] and math.isclose(tied[0], tied[2])


def test_learned_reward_ranks_heldout_and_fresh_pairs(trained: tuple[RewardFit, Segments]
                                                      ) -> None:
    fit, seg = trained
    assert fit.table.shape == (IRON.n_env_states, IRON.n_dfa_states, IRON.n_actions)
    assert fit.table.dtype == np.float32
    assert fit.heldout_accuracy >= 0.9
    assert fit.seconds > 0 and math.isfinite(fit.train_loss)
    rng = np.random.default_rng(123)
    fresh = rollout_segments(IRON, 2000, 30, rng)
    prefs = preferences(subtask_scores(IRON, fresh), 5000, rng)
    returns = segment_returns(fit.table, fresh, IRON)
    assert preference_accuracy(returns, prefs) >= 0.9


def test_learned_reward_prefers_the_optimal_trajectory(trained: tuple[RewardFit, Segments]
                                                       ) -> None:
    # Whole trajectories from the start state: the optimal plan (continued in the
    # absorbing accepting state) against random ones, which rarely finish.
    fit, _ = trained
    plan = optimal_plan(IRON)
    horizon = len(plan) + 5
    s, q = IRON.initial
    states, dfa_states = [s], [q]
    actions = [*plan, *[0] * 5]
    for a in actions:
        out = IRON.step(np.array([s]), np.array([q]), np.array([a]))
        s, q = int(out.states[0]), int(out.dfa_states[0])
        states.append(s)
        dfa_states.append(q)
    best = Segments.from_states(IRON, states, dfa_states, actions)
    assert IRON.accepting[best.dfa_states[0, -1]]
    randoms = rollout_segments(IRON, 300, horizon, np.random.default_rng(5), coverage=False)
    scores = subtask_scores(IRON, randoms)
    worse = scores < subtask_scores(IRON, best)[0]
    assert worse.mean() > 0.9
    r_best = segment_returns(fit.table, best, IRON)[0]
    r_random = segment_returns(fit.table, randoms, IRON)
    assert (r_best > r_random[worse]).all()


def test_absorbing_states_in_the_export(trained: tuple[RewardFit, Segments]) -> None:
    fit, _ = trained
    assert fit.visited.shape == fit.table.shape and fit.visited.any()
    acc = IRON.accepting
    assert (fit.table[:, acc] == fit.model.numpy_table()[fit.visited].max()).all()
    raw = export_table(fit.model, IRON, "learned")
    assert np.array_equal(raw, fit.model.numpy_table())
    assert np.array_equal(raw[:, ~acc], fit.table[:, ~acc])


def test_bt_option_trains_and_seeds_repeat() -> None:
    rng = np.random.default_rng(1)
    seg = rollout_segments(IRON, 600, 30, rng)
    prefs = preferences(subtask_scores(IRON, seg), 3000, rng)
    bt = train_reward(IRON, seg, prefs, RewardConfig(loss="bt", epochs=5))
    assert bt.heldout_accuracy >= 0.8
    a = train_reward(IRON, seg, prefs, RewardConfig(epochs=2), seed=3)
    b = train_reward(IRON, seg, prefs, RewardConfig(epochs=2), seed=3)
    assert np.array_equal(a.table, b.table)


def test_continue_training_a_model() -> None:
    rng = np.random.default_rng(2)
    seg = rollout_segments(IRON, 500, 30, rng)
    prefs = preferences(subtask_scores(IRON, seg), 2000, rng)
    first = train_reward(IRON, seg, prefs, RewardConfig(epochs=1))
    more = rollout_segments(IRON, 500, 30, rng)
    again = train_reward(IRON, more, preferences(subtask_scores(IRON, more), 2000, rng),
                         RewardConfig(epochs=0), model=first.model)
    assert again.model is first.model
    assert np.array_equal(again.table, first.table)  # zero epochs: the same table
    later = train_reward(IRON, more, preferences(subtask_scores(IRON, more), 2000, rng),
                         RewardConfig(epochs=3), model=first.model)
    assert not np.array_equal(later.table, first.table)
    with pytest.raises(RlafError, match="made for this product"):
        train_reward(IRON, seg, prefs, model=TableReward(2, 2, 2))


def test_non_finite_lr_and_loss_are_clear_errors() -> None:
    with pytest.raises(RlafError, match="lr=nan"):
        RewardConfig(lr=float("nan"))
    with pytest.raises(RlafError, match="loss"):
        RewardConfig(loss="mse")
    rng = np.random.default_rng(3)
    seg = rollout_segments(IRON, 100, 10, rng)
    prefs = preferences(subtask_scores(IRON, seg), 300, rng)
    model = TableReward.for_product(IRON)
    with torch.no_grad():
        model.table[seg.flat_sa(IRON)[0, 0]] = float("nan")
    with pytest.raises(RlafError, match="non-finite.*lower lr"):
        train_reward(IRON, seg, prefs, RewardConfig(epochs=1), model=model)
