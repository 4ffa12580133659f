"""The table reward model: losses, training on real envs, export, continuing, clear errors."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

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
    _Adam,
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

ROOT = Path(__file__).resolve().parent.parent
LABELS = st.sampled_from([0.0, 0.5, 1.0])
RETURNS = st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), LABELS),
                   min_size=1, max_size=30)


@pytest.fixture(scope="module")
def trained(iron: TabularProduct) -> tuple[RewardFit, Segments]:
    """The static variant's reward stage as the prototype ran it: 3000 coverage segments."""
    fit, seg, _ = learn_reward(iron, np.random.default_rng(0), n_segments=3000, length=30)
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


def test_learned_reward_ranks_heldout_and_fresh_pairs(
        iron: TabularProduct, trained: tuple[RewardFit, Segments]) -> None:
    fit, seg = trained
    assert fit.table.shape == (iron.n_env_states, iron.n_dfa_states, iron.n_actions)
    assert fit.table.dtype == np.float32
    assert fit.heldout_accuracy >= 0.9
    assert fit.seconds > 0 and math.isfinite(fit.train_loss)
    rng = np.random.default_rng(123)
    fresh = rollout_segments(iron, 2000, 30, rng)
    prefs = preferences(subtask_scores(iron, fresh), 5000, rng)
    returns = segment_returns(fit.table, fresh, iron)
    assert preference_accuracy(returns, prefs) >= 0.9


def test_learned_reward_prefers_the_optimal_trajectory(
        iron: TabularProduct, trained: tuple[RewardFit, Segments]) -> None:
    # Whole trajectories from the start state: the optimal plan (continued in the
    # absorbing accepting state) against random ones, which rarely finish.
    fit, _ = trained
    plan = optimal_plan(iron)
    horizon = len(plan) + 5
    s, q = iron.initial
    states, dfa_states = [s], [q]
    actions = [*plan, *[0] * 5]
    for a in actions:
        out = iron.step(np.array([s]), np.array([q]), np.array([a]))
        s, q = int(out.states[0]), int(out.dfa_states[0])
        states.append(s)
        dfa_states.append(q)
    best = Segments.from_states(iron, states, dfa_states, actions)
    assert iron.accepting[best.dfa_states[0, -1]]
    randoms = rollout_segments(iron, 300, horizon, np.random.default_rng(5), coverage=False)
    scores = subtask_scores(iron, randoms)
    worse = scores < subtask_scores(iron, best)[0]
    assert worse.mean() > 0.9
    r_best = segment_returns(fit.table, best, iron)[0]
    r_random = segment_returns(fit.table, randoms, iron)
    assert (r_best > r_random[worse]).all()


def test_absorbing_states_in_the_export(iron: TabularProduct,
                                        trained: tuple[RewardFit, Segments]) -> None:
    fit, _ = trained
    assert fit.visited.shape == fit.table.shape and fit.visited.any()
    acc = iron.accepting
    assert (fit.table[:, acc] == fit.model.numpy_table()[fit.visited].max()).all()
    with pytest.raises(ValueError, match="absorbing='none'.*bounds"):
        export_table(fit.model, iron, "none")
    raw = export_table(fit.model, iron, "learned")
    assert np.array_equal(raw, fit.model.numpy_table())
    assert np.array_equal(raw[:, ~acc], fit.table[:, ~acc])


def test_bt_option_trains_and_seeds_repeat(iron: TabularProduct) -> None:
    rng = np.random.default_rng(1)
    seg = rollout_segments(iron, 600, 30, rng)
    prefs = preferences(subtask_scores(iron, seg), 3000, rng)
    bt = train_reward(iron, seg, prefs, RewardConfig(loss="bt", epochs=5))
    assert bt.heldout_accuracy >= 0.8
    a = train_reward(iron, seg, prefs, RewardConfig(epochs=2), seed=3)
    b = train_reward(iron, seg, prefs, RewardConfig(epochs=2), seed=3)
    assert np.array_equal(a.table, b.table)


def test_continue_training_a_model(iron: TabularProduct) -> None:
    rng = np.random.default_rng(2)
    seg = rollout_segments(iron, 500, 30, rng)
    prefs = preferences(subtask_scores(iron, seg), 2000, rng)
    first = train_reward(iron, seg, prefs, RewardConfig(epochs=1))
    more = rollout_segments(iron, 500, 30, rng)
    again = train_reward(iron, more, preferences(subtask_scores(iron, more), 2000, rng),
                         RewardConfig(epochs=0), model=first.model)
    assert again.model is first.model
    assert np.array_equal(again.table, first.table)  # zero epochs: the same table
    later = train_reward(iron, more, preferences(subtask_scores(iron, more), 2000, rng),
                         RewardConfig(epochs=3), model=first.model)
    assert not np.array_equal(later.table, first.table)
    with pytest.raises(ValueError, match="made for this product"):
        train_reward(iron, seg, prefs, model=TableReward(2, 2, 2))


def test_non_finite_lr_and_loss_are_clear_errors(iron: TabularProduct) -> None:
    with pytest.raises(RlafError, match="lr=nan"):
        RewardConfig(lr=float("nan"))
    with pytest.raises(RlafError, match="loss"):
        RewardConfig(loss="mse")
    rng = np.random.default_rng(3)
    seg = rollout_segments(iron, 100, 10, rng)
    prefs = preferences(subtask_scores(iron, seg), 300, rng)
    model = TableReward.for_product(iron)
    with torch.no_grad():
        model.table[seg.flat_sa(iron)[0, 0]] = float("nan")
    with pytest.raises(RlafError, match="non-finite.*lower lr"):
        train_reward(iron, seg, prefs, RewardConfig(epochs=1), model=model)
    # A step too large for float32 overflows the table: a divergence, not a torch error.
    with pytest.raises(RlafError, match="non-finite.*lower lr"):
        train_reward(iron, seg, prefs, RewardConfig(epochs=1, lr=1e38))


@pytest.mark.parametrize("weight_decay", [0.0, 0.01])
def test_adam_takes_the_steps_of_torch_optim_adam(weight_decay: float) -> None:
    # Fixed data: 40 pairs of 6-step segments over a 30-entry table, Bradley-Terry (smooth,
    # so both optimisers see the same gradients), 25 steps in float64.
    gen = torch.Generator().manual_seed(0)
    start = torch.randn(30, generator=gen, dtype=torch.float64)
    idx = torch.randint(30, (40, 2, 6), generator=gen)
    label = torch.randint(3, (40,), generator=gen).to(torch.float64) / 2

    def loss(table: torch.Tensor) -> torch.Tensor:
        returns = table[idx].sum(dim=2)
        return bt_loss(returns[:, 0], returns[:, 1], label)

    ours, theirs = torch.nn.Parameter(start.clone()), torch.nn.Parameter(start.clone())
    opt = _Adam(ours, lr=0.05, weight_decay=weight_decay)
    ref = torch.optim.Adam([theirs], lr=0.05, weight_decay=weight_decay)
    for _ in range(25):
        opt.step(loss(ours))
        ref.zero_grad()
        loss(theirs).backward()
        ref.step()
        torch.testing.assert_close(ours.detach(), theirs.detach(), rtol=1e-12, atol=1e-12)
    assert not torch.equal(ours.detach(), start)


def test_training_a_reward_does_not_import_torch_dynamo() -> None:
    # The reason _Adam is not torch.optim.Adam: its first step imports torch._dynamo.
    code = ("import sys, numpy as np\n"
            "from rlaf_learn.tasks.product import TabularProduct\n"
            "from rlaf_learn.feedback.reward_model import RewardConfig, learn_reward\n"
            "p = TabularProduct.from_env('rlaf/IronSword-v0')\n"
            "learn_reward(p, np.random.default_rng(0), n_segments=50, length=5,\n"
            "             config=RewardConfig(epochs=1, weight_decay=0.01))\n"
            "print('torch._dynamo' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.stdout.strip() == "False", out.stderr
