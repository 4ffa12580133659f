"""The ``online`` method: relabelling, the potential form, the Q correction, and a run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rlaf_learn.agents.q_learning import QConfig, QLearner, optimal_q
from rlaf_learn.experiments.train import (
    EvalConfig,
    TrainConfig,
    TrainingInterrupted,
    resume,
    train,
)
from rlaf_learn.methods.online import OnlineMethod, OnlineSettings, relabel_windows, shaped_table
from rlaf_learn.methods.rlaf import DynamicSettings
from rlaf_learn.tasks.product import TabularProduct


@pytest.fixture(scope="module")
def dungeon() -> TabularProduct:
    return TabularProduct.from_env("rlaf/DungeonQuest-v0")


def test_relabelling_gives_the_compilers_run(dungeon: TabularProduct) -> None:
    rng = np.random.default_rng(0)
    states = rng.integers(dungeon.n_env_states, size=(20, 16))
    live = np.flatnonzero(~dungeon.done)
    start = rng.choice(live, size=20)
    runs = relabel_windows(dungeon, states, start)
    dfa, labels = dungeon.dfa, dungeon.model.label_sets
    for row, q0, got in zip(states, start, runs, strict=True):
        # The compiler's own run from q0 over the labels of the later states, frozen
        # once it is done (the product episode ends there).
        want = [int(q0)]
        for s in row[1:]:
            q = want[-1]
            want.append(q if dungeon.done[q] else dfa.step(q, labels[dungeon.label_ids[s]]))
        assert got.tolist() == want


def _greedy(q: np.ndarray, product: TabularProduct) -> np.ndarray:
    live = ~product.flat_done
    return np.asarray(q[live].argmax(axis=1))


def test_the_potential_keeps_the_optimal_policy(dungeon: TabularProduct) -> None:
    rng = np.random.default_rng(1)
    gamma = 0.95
    plain = shaped_table(dungeon, np.zeros(dungeon.flat_done.size), gamma, 1.0)
    phi = np.where(dungeon.flat_done, 0.0, -rng.uniform(0, 30, dungeon.flat_done.size))
    shaped = shaped_table(dungeon, phi, gamma, 1.0)
    q0, q1 = optimal_q(dungeon, plain, gamma), optimal_q(dungeon, shaped, gamma)
    # Shaped values are the plain ones minus the potential, so the greedy policy is equal.
    live = ~dungeon.flat_done
    assert np.allclose(q1[live], q0[live] - phi[live, None], atol=1e-6)
    # Ties aside (several shortest moves), the greedy actions agree.
    best0 = q0[live] >= q0[live].max(axis=1, keepdims=True) - 1e-9
    assert best0[np.arange(best0.shape[0]), _greedy(q1, dungeon)].all()


def test_the_q_correction_keeps_a_converged_policy_when_phi_shifts(
        dungeon: TabularProduct) -> None:
    gamma = 0.95
    method = OnlineMethod(dungeon, OnlineSettings(), gamma=gamma, seed=0)
    table = method.start(np.random.default_rng(0))
    learner = QLearner(dungeon, QConfig(gamma=gamma, counterfactual=True), table)
    learner.q = optimal_q(dungeon, table, gamma).copy()
    live = ~dungeon.flat_done
    before = learner.q[live].copy()
    best = before >= before.max(axis=1, keepdims=True) - 1e-9
    method.tried[:] = True
    old = method.phi.copy()
    method.phi = np.where(method._free, old + 5.0, 0.0)  # a constant change of potential
    learner.q += np.where(method._free, old - method.phi, 0.0)[:, None]
    learner.set_table(method._table())
    assert best[np.arange(best.shape[0]), _greedy(learner.q, dungeon)].all()
    # ... and the corrected table is the fixed point of the new reward.
    again = optimal_q(dungeon, method._table(), gamma)
    assert np.allclose(again[live], learner.q[live], atol=1e-6)


def test_online_learns_the_optimal_policy(tmp_path) -> None:  # type: ignore[no-untyped-def]
    config = TrainConfig(env="rlaf/IronSword-v0", method="online", steps=60_000,
                         evaluation=EvalConfig(eval_every=2048))
    summary = train(config, tmp_path)
    assert summary["success_rate"] == 1.0 and summary["mean_length"] == 23
    assert summary["reward_fits"] >= 1 and summary["windows"] > 0
    assert summary["reward_env_steps"] == 0  # every step is the agent's own


@pytest.mark.parametrize("method, settings", [
    ("online", OnlineSettings(max_windows=64, fit_windows=16, refit_steps=256)),
    ("dynamic", DynamicSettings(round_steps=2048, round_segments=20, round_length=20)),
])
def test_a_resumed_run_of_own_experience_equals_the_uninterrupted_one(
        tmp_path: Path, method: str, settings: object) -> None:
    """The methods that learn from the agent's own episodes checkpoint what they were
    collecting (online's ring of windows, full here; dynamic's episode starts)."""
    config = TrainConfig(env="rlaf/IronSword-v0", method=method, steps=12_000,
                         agent=QConfig(n_envs=16), settings=settings)
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    train(config, whole)
    calls = [0]

    def stop() -> bool:
        calls[0] += 1
        return calls[0] == 7

    with pytest.raises(TrainingInterrupted):
        train(config, cut, should_stop=stop)
    resume(cut)
    assert (cut / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()
    a, b = (json.loads((d / "summary.json").read_text()) for d in (whole, cut))
    timeless = {k for k in a if k.endswith("_s") or k == "steps_per_s"}
    assert {k: v for k, v in a.items() if k not in timeless} == \
        {k: v for k, v in b.items() if k not in timeless}
