"""Vectorised tabular Q-learning: convergence to the value-iteration optimum, the batch
semantics (mean TD error of repeated pairs), counterfactual replay, absorbing acceptance."""

from __future__ import annotations

import numpy as np
import pytest

import rlaf_learn  # noqa: F401  (registers the envs)
from rlaf_learn.agents.q_learning import (
    QConfig,
    QLearner,
    RewardTable,
    absorbing_values,
    evaluate,
    optimal_q,
)
from rlaf_learn.settings import SettingError
from rlaf_learn.tasks.ground_truth import episode_outcome
from rlaf_learn.tasks.product import TabularProduct
from rlaf_learn.tasks.solve import optimal_plan, optimal_steps


def _live_valid_rows(p: TabularProduct) -> np.ndarray:
    valid = np.zeros(p.n_env_states, dtype=bool)
    valid[p.model.valid_states] = True
    return np.repeat(valid, p.n_dfa_states) & ~p.flat_done


def test_converges_to_value_iteration_optimum(iron: TabularProduct) -> None:
    # Off-policy (epsilon = 1) from coverage starts visits every product state-action,
    # so Q must reach Q* of the known-reward product MDP everywhere that matters.
    table = RewardTable.ending(iron.flat_reward)
    q_star = optimal_q(iron, table, gamma=0.9)
    cfg = QConfig(gamma=0.9, n_envs=256, epsilon_start=1.0, epsilon_end=1.0,
                  coverage_starts=True, max_episode_steps=50)
    agent = QLearner(iron, cfg, table)
    agent.run(1_000_000, np.random.default_rng(0))
    rows = _live_valid_rows(iron)
    np.testing.assert_allclose(agent.q[rows], q_star[rows], atol=1e-6)
    ev = evaluate(iron, agent.q, 5, 100, np.random.default_rng(1))
    assert ev.success_rate == 1.0 and ev.mean_length == optimal_steps(iron)


def test_on_policy_learner_finds_the_optimal_episode(iron: TabularProduct) -> None:
    cfg = QConfig(n_envs=64, epsilon_decay_steps=100_000, max_episode_steps=100)
    agent = QLearner(iron, cfg, RewardTable.ending(iron.flat_reward))
    batch = agent.run(200_000, np.random.default_rng(0))
    assert len(batch) > 0 and batch.env_steps.max() <= agent.env_steps
    ev = evaluate(iron, agent.q, 10, 100, np.random.default_rng(0))
    assert ev.success_rate == 1.0 and ev.mean_length == 23


def test_single_copy(iron: TabularProduct) -> None:
    agent = QLearner(iron, QConfig(n_envs=1, epsilon_decay_steps=20_000),
                     RewardTable.ending(iron.flat_reward))
    agent.run(30_000, np.random.default_rng(3))
    assert agent.env_steps == 30_000
    assert evaluate(iron, agent.q, 3, 100, np.random.default_rng(0)).success_rate == 1.0


def test_repeated_pairs_get_the_mean_td_error(iron: TabularProduct) -> None:
    # 32 copies at the start state, one batch step: every updated entry must equal
    # lr * r (the mean of identical TD errors), never a multiple of it (the sum).
    cfg = QConfig(n_envs=32, epsilon_start=1.0, epsilon_end=1.0, lr=0.5)
    table = RewardTable.ending(np.ones_like(iron.flat_reward))
    agent = QLearner(iron, cfg, table)
    agent.run(32, np.random.default_rng(0))
    start = iron.flat_index(*iron.initial)
    row = agent.q[start]
    assert set(np.round(row, 12)) <= {0.0, 0.5}
    assert (row == 0.5).sum() >= 2  # several actions were tried, most of them repeatedly


def test_counterfactual_updates_every_live_dfa_state(iron: TabularProduct) -> None:
    cfg = QConfig(n_envs=1, epsilon_start=1.0, epsilon_end=1.0, counterfactual=True)
    agent = QLearner(iron, cfg, RewardTable.ending(np.ones_like(iron.flat_reward)))
    agent.run(1, np.random.default_rng(0))
    s0 = iron.initial[0]
    rows = agent.q[s0 * iron.n_dfa_states + np.arange(iron.n_dfa_states)]
    live = ~iron.done
    assert (rows[live] != 0).sum(axis=1).tolist() == [1] * int(live.sum())
    assert (agent.q != 0).sum() == live.sum()  # nothing else moved


def test_absorbing_value_of_a_constant_reward(iron: TabularProduct) -> None:
    r = np.full_like(iron.flat_reward, 2.0)
    v = absorbing_values(iron, r, 0.9)
    done = iron.flat_done
    np.testing.assert_allclose(v[done], 2.0 / (1 - 0.9), rtol=1e-6)
    assert (v[~done] == 0).all()


def test_absorbing_acceptance_avoids_the_termination_trap(iron: TabularProduct) -> None:
    # A positive reward everywhere, a bit higher in the accepting states: when episodes
    # simply end at acceptance, never finishing is optimal (DESIGN 5.1, trap 2); with
    # acceptance absorbing under the same reward, finishing is.
    q_of_state = np.tile(np.arange(iron.n_dfa_states), iron.n_env_states)
    r = np.where(iron.accepting[q_of_state], 2.0, 1.0)[:, None] * np.ones(iron.n_actions)
    ending = RewardTable.ending(r)
    absorbing = RewardTable(r, absorbing_values(iron, r, 0.99))
    rng = np.random.default_rng(0)
    assert evaluate(iron, optimal_q(iron, ending, 0.99), 5, 100, rng).success_rate == 0.0
    ev = evaluate(iron, optimal_q(iron, absorbing, 0.99), 5, 100, rng)
    assert ev.success_rate == 1.0 and ev.mean_length == optimal_steps(iron)


def test_evaluate_reports_ground_truth(iron: TabularProduct) -> None:
    q_star = optimal_q(iron, RewardTable.ending(iron.flat_reward), 0.99)
    ev = evaluate(iron, q_star, 4, 100, np.random.default_rng(0))
    # Replay one optimal plan and score it with the ground-truth module.
    s = iron.initial[0]
    trace = [iron.model.labels(s)]
    for a in optimal_plan(iron):
        s = int(iron.env_next[s, a])
        trace.append(iron.model.labels(s))
    truth = episode_outcome(iron.dfa, trace)
    assert truth.success and ev.success.all()
    assert ev.mean_length == truth.length
    assert ev.mean_true_return == pytest.approx(truth.true_return)


def test_arrays_round_trip_continues_identically(iron: TabularProduct) -> None:
    cfg = QConfig(n_envs=16, epsilon_decay_steps=10_000)
    a = QLearner(iron, cfg, RewardTable.ending(iron.flat_reward))
    rng = np.random.default_rng(5)
    a.run(5_000, rng)
    b = QLearner(iron, cfg, RewardTable.ending(iron.flat_reward))
    b.load_arrays({k: v.copy() for k, v in a.arrays().items()})
    state = rng.bit_generator.state
    out_a = a.run(5_000, rng)
    rng2 = np.random.default_rng()
    rng2.bit_generator.state = state
    out_b = b.run(5_000, rng2)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(out_a.length, out_b.length)


def test_bad_shapes_are_refused(iron: TabularProduct) -> None:
    with pytest.raises(SettingError, match="n_envs"):
        QConfig(n_envs=0)
    with pytest.raises(ValueError, match="shape"):
        QLearner(iron, QConfig(), RewardTable.ending(np.zeros((3, 4))))
