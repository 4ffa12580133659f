"""The methods: baseline rewards read off the DFA, the learned table's anchoring, the
registry, and the episode log."""

from __future__ import annotations

import numpy as np
import pytest

import rlaf_learn  # noqa: F401  (registers the envs)
from rlaf_learn.agents.q_learning import EpisodeBatch, QConfig, RewardTable
from rlaf_learn.experiments.episode_log import EpisodeLog
from rlaf_learn.experiments.train import TrainConfig, resolve, train
from rlaf_learn.methods import METHODS, Method, get_method, register_method
from rlaf_learn.methods.baselines import lpopl_table, rm_table, shaping_table
from rlaf_learn.methods.rlaf import learned_table
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec.errors import RlafError


def _step_reward(p: TabularProduct, table: RewardTable, q: int, label: frozenset[str]) -> float:
    """The table's reward of arriving, from DFA state q, on a cell labelled ``label``."""
    lid = p.model.label_sets.index(label)
    s, a = map(int, np.argwhere(p.label_ids[p.env_next] == lid)[0])
    return float(table.reward[s * p.n_dfa_states + q, a])


def test_registry_names_are_the_cli_methods() -> None:
    assert {"static", "dynamic", "known", "shaping", "rm", "crm", "lpopl"} <= set(METHODS)
    assert get_method("crm").counterfactual and not get_method("rm").counterfactual
    assert get_method("static").learned and not get_method("known").learned


def test_unknown_method_suggests_a_name() -> None:
    with pytest.raises(RlafError, match="did you mean 'static'"):
        get_method("statci")


def test_rewards_depend_on_dfa_state_and_label_only(iron: TabularProduct) -> None:
    # Keyed by (q, label of s'), never by (q, q'): two moves onto equally labelled
    # cells from the same DFA state earn the same.
    lab = iron.label_ids[iron.env_next]  # (S, A)
    for table in (shaping_table(iron), rm_table(iron), lpopl_table(iron, 0.9)):
        r = table.reward.reshape(iron.n_env_states, iron.n_dfa_states, iron.n_actions)
        for q in range(iron.n_dfa_states):
            for lid in range(len(iron.model.label_sets)):
                assert np.unique(r[:, q, :][lab == lid]).size <= 1


def test_shaping_rewards_progress(iron: TabularProduct) -> None:
    table = shaping_table(iron)
    q0 = iron.initial[1]
    assert _step_reward(iron, table, q0, frozenset({"wood"})) == pytest.approx(1.0)
    assert _step_reward(iron, table, q0, frozenset({"stone"})) == pytest.approx(-0.1)
    assert _step_reward(iron, table, q0, frozenset()) == pytest.approx(-0.1)


def test_reward_machine_values(iron: TabularProduct) -> None:
    table = rm_table(iron)
    q0 = iron.initial[1]
    assert _step_reward(iron, table, q0, frozenset({"wood"})) == pytest.approx(4.9)
    assert _step_reward(iron, table, q0, frozenset({"table"})) == pytest.approx(-1.1)
    assert _step_reward(iron, table, q0, frozenset()) == pytest.approx(-0.1)
    # The last step, iron sword crafted at the table: acceptance.
    last = int(np.flatnonzero(iron.dfa_distance == 1)[0])
    assert _step_reward(iron, table, last, frozenset({"table"})) == pytest.approx(9.9)


def test_lpopl_is_potential_based(iron: TabularProduct) -> None:
    gamma = 0.9
    table = lpopl_table(iron, gamma)
    q0 = iron.initial[1]
    q1 = int(iron.delta[q0, iron.model.label_sets.index(frozenset({"wood"}))])
    d = iron.dfa_distance
    want = -0.1 + gamma * -d[q1] + d[q0]
    assert _step_reward(iron, table, q0, frozenset({"wood"})) == pytest.approx(want)
    assert _step_reward(iron, table, q0, frozenset()) == pytest.approx(-0.1 + (1 - gamma) * d[q0])


def test_learned_table_is_anchored_and_fills_unvisited(iron: TabularProduct) -> None:
    rng = np.random.default_rng(0)
    raw = rng.normal(size=(iron.n_env_states, iron.n_dfa_states, iron.n_actions))
    visited = np.ones(raw.shape, dtype=bool)
    acc = int(np.flatnonzero(iron.accepting)[0])
    visited[:, acc, :] = False
    table, scale = learned_table(iron, 3.0 * raw + 7.0, 0.9, visited)
    r = table.reward.reshape(raw.shape)
    assert r.max() == pytest.approx(0.0) and np.median(r) == pytest.approx(-1.0)
    assert scale > 0
    np.testing.assert_allclose(r[:, acc, :], 0.0)  # acceptance: the best the model knows
    # Absorbing acceptance with reward 0 is worth 0 forever.
    np.testing.assert_allclose(table.terminal_value[iron.flat_done], 0.0, atol=1e-6)
    with pytest.raises(RlafError, match="non-finite"):
        learned_table(iron, np.full(raw.shape, np.nan), 0.9)


def test_episode_log_csv(tmp_path) -> None:  # type: ignore[no-untyped-def]
    log = EpisodeLog()
    log.extend(EpisodeBatch(np.array([10, 20]), np.array([5, 7]), np.array([True, False]),
                            np.array([1.25, -0.7])), offset=100)
    log.extend(EpisodeBatch(np.array([30]), np.array([9]), np.array([True]), np.array([2.0])))
    log.write_csv(tmp_path / "m.csv")
    assert (tmp_path / "m.csv").read_text().splitlines() == [
        "env_steps,episode,length,success,true_return",
        "110,1,5,1,1.2500", "120,2,7,0,-0.7000", "30,3,9,1,2.0000"]
    again = EpisodeLog.from_arrays(log.arrays())
    assert len(again) == 3 and again.recent(2) == (0.5, 8.0)


def test_a_registered_method_runs_through_the_unchanged_runner(tmp_path) -> None:  # type: ignore[no-untyped-def]
    @register_method
    class StepCost(Method):
        """-1 a step until acceptance: the shortest way to finish is the best."""

        name = "step-cost-test"
        summary = "-1 a step"

        def start(self, rng: np.random.Generator) -> RewardTable:
            return RewardTable.ending(-np.ones_like(self.product.flat_reward))

    try:
        summary = train(TrainConfig(env="rlaf/IronSword-v0", method="step-cost-test",
                                    steps=200_000,
                                    agent=QConfig(epsilon_decay_steps=100_000)), tmp_path)
        assert summary["method"] == "step-cost-test" and summary["success_rate"] == 1.0
    finally:
        del METHODS["step-cost-test"]


def test_every_method_resolves_with_defaults() -> None:
    for name in METHODS:
        c = resolve(TrainConfig(env="rlaf/BuildingBridge-v0", method=name))
        assert c.steps and c.evaluation.next_point(0) == c.evaluation.eval_every
        assert c.agent.max_episode_steps == 150 and c.settings is not None
