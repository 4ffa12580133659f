"""The product MDP: the gymnasium wrapper and the batched array form agree."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlaf_learn  # noqa: F401  (registers the environments)
import rlaf_spec
from rlaf_learn.envs import GridWorld, env_ids
from rlaf_learn.tasks.ground_truth import known_reward
from rlaf_learn.tasks.product import ProductWrapper, TabularProduct, resolve_dfa
from rlaf_learn.tasks.solve import optimal_plan
from rlaf_spec.errors import RlafError

DISCRETE = env_ids(discrete=True)


@pytest.mark.parametrize("env_id", env_ids())
def test_check_env_on_the_wrapper(env_id: str) -> None:
    for mode in ("auto", "flat", "dict"):
        env = ProductWrapper(gym.make(env_id, render_mode="rgb_array"), observation=mode)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*different from the unwrapped")
            check_env(env)


def test_reset_reads_the_first_label() -> None:
    env = ProductWrapper(gym.make("rlaf/IronSword-v0"))
    obs, info = env.reset(seed=0, options={"state": 0})  # (0, 0) is wood
    q_wood = env.dfa.step(env.dfa.initial, {"wood"})
    assert q_wood != env.dfa.initial
    assert obs == (0, q_wood) and info["dfa_state"] == q_wood
    assert info["labels"] == {"wood"} and not info["progressed"] and not info["accepted"]
    obs, info = env.reset(options={"state": 0, "dfa_state": 3})
    assert obs == (0, 3)
    obs, info = env.reset(seed=1)
    assert obs == (env.unwrapped.model.initial, env.dfa.initial)  # type: ignore[attr-defined]


def test_optimal_plan_accepts_and_returns_the_known_reward(
        tabular: Callable[[str], TabularProduct]) -> None:
    env = ProductWrapper(gym.make("rlaf/DungeonQuest-v0"))
    plan = optimal_plan(tabular("rlaf/DungeonQuest-v0"))
    _, info = env.reset(seed=0)
    total, progressed = 0.0, 0
    for t, a in enumerate(plan):
        _, r, term, trunc, info = env.step(a)
        total += r
        progressed += info["progressed"]
        assert r == info["known_reward"]
        assert term == (t == len(plan) - 1) and not trunc
    assert info["accepted"] and progressed == 4  # key, chest, shield, dragon
    assert total <= 3 * 3 + 9 - 0.1 * len(plan) + 1e-9


def test_rejecting_sink_terminates() -> None:
    dfa = rlaf_spec.compile("seq(wood, table) & G !stone", props=["wood", "table", "stone"])
    env = ProductWrapper(gym.make("rlaf/IronSword-v0"), dfa)
    env.reset(seed=0, options={"state": 3})  # (0, 3), left of the stone
    _, r, term, trunc, info = env.step(2)
    assert term and info["rejected"] and not info["accepted"] and not trunc


def test_truncation_at_the_step_limit() -> None:
    env = ProductWrapper(gym.make("rlaf/IronSword-v0"))
    env.reset(seed=0)
    steps = 0
    trunc = term = False
    while not (trunc or term):
        _, _, term, trunc, _ = env.step(1)  # down: blocked by rock, never progresses
        steps += 1
    assert trunc and not term and steps == gym.spec("rlaf/IronSword-v0").max_episode_steps


def test_frozen_lake_with_labelled_cells() -> None:
    dfa = rlaf_spec.compile("seq(gift, goal)")
    cells = {2: {"gift"}, 15: {"goal"}}
    env = ProductWrapper(gym.make("FrozenLake-v1", is_slippery=False), dfa,
                         labeller=lambda obs, info: cells.get(int(obs), ()))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*different from the unwrapped")
        check_env(env, skip_render_check=True)  # FrozenLake draws with pygame
    obs, info = env.reset(seed=0)
    assert obs == (0, dfa.initial)
    rewards = []
    for a in (2, 2, 1, 1, 1, 2):  # right, right (gift), down x3, right (goal)
        obs, r, term, trunc, info = env.step(a)
        rewards.append(r)
    assert term and info["accepted"] and obs[0] == 15
    assert rewards[1] == pytest.approx(2.9) and rewards[-1] == pytest.approx(8.9)


def test_flat_observation_is_features_and_one_hot() -> None:
    env = ProductWrapper(gym.make("rlaf/IronSword-v0"), observation="flat")
    obs, _ = env.reset(seed=0)
    q = env.dfa.initial
    assert obs.shape == (2 + env.dfa.states,)
    np.testing.assert_allclose(obs[:2], [0.5, 0.25])
    assert obs[2 + q] == 1.0 and obs[2:].sum() == 1.0


def test_no_default_spec_for_foreign_envs() -> None:
    with pytest.raises(RlafError, match="pass spec="):
        ProductWrapper(gym.make("FrozenLake-v1"))
    with pytest.raises(RlafError, match="known ids"):
        TabularProduct.from_env("rlaf/Nope-v0")
    with pytest.raises(RlafError, match="continuous"):
        TabularProduct.from_env("rlaf/IronSwordContinuous-v0")
    assert resolve_dfa(None, "rlaf/IronSword-v0").states == 7


@pytest.mark.parametrize("env_id", DISCRETE)
def test_batched_step_agrees_with_the_wrapper(tabular: Callable[[str], TabularProduct],
                                              env_id: str) -> None:
    batch, horizon = 8, 60
    product = tabular(env_id)
    rng = np.random.default_rng(0)
    s, q = product.reset(batch, rng, coverage=True)
    s[0], q[0] = product.initial  # one copy from the real start
    actions = rng.integers(product.n_actions, size=(horizon, batch))
    wrappers = [ProductWrapper(gym.make(env_id)) for _ in range(batch)]
    for i, w in enumerate(wrappers):
        obs, _ = w.reset(seed=i, options={"state": int(s[i]), "dfa_state": int(q[i])})
        assert obs == (s[i], q[i])
    live = np.ones(batch, dtype=bool)
    for t in range(horizon):
        out = product.step(s, q, actions[t])
        for i, w in enumerate(wrappers):
            if not live[i]:
                continue
            obs, r, term, _, info = w.step(int(actions[t, i]))
            assert obs == (out.states[i], out.dfa_states[i]), (t, i)
            assert r == pytest.approx(out.rewards[i])
            assert term == out.terminated[i] and info["progressed"] == out.progressed[i]
            live[i] = not term
        flat = product.flat_index(s, q)
        np.testing.assert_array_equal(product.flat_next[flat, actions[t]],
                                      product.flat_index(out.states, out.dfa_states))
        np.testing.assert_allclose(product.flat_reward[flat, actions[t]], out.rewards)
        s, q = out.states, out.dfa_states


def test_reward_table_is_the_known_reward(tabular: Callable[[str], TabularProduct]) -> None:
    product = tabular("rlaf/BlindCraftsman-v0")
    for qq in range(product.n_dfa_states):
        for j, letter in enumerate(product.model.label_sets):
            assert product.reward[qq, j] == known_reward(product.dfa, qq, letter)
            assert product.delta[qq, j] == product.dfa.step(qq, letter)


def test_custom_layout_product() -> None:
    env = GridWorld("w.@.t", task="iron_sword")
    dfa = rlaf_spec.compile("seq(wood, table)", props=["wood", "table"])
    product = TabularProduct(env.model, dfa)
    s, q = product.reset(1)
    out = product.step(s, q, np.array([0]))  # left: not there yet
    assert not out.progressed[0]
    out = product.step(out.states, out.dfa_states, np.array([0]))  # left: wood
    assert out.progressed[0] and not out.terminated[0]


@pytest.mark.parametrize("env_id", env_ids(discrete=False))
def test_continuous_tasks_are_solvable_by_replaying_the_grid_plan(env_id: str) -> None:
    from rlaf_learn.envs.continuous import velocity_plan
    from rlaf_learn.envs.registry import ENVS

    env = ProductWrapper(gym.make(env_id))
    grid = TabularProduct(GridWorld(ENVS[env_id].kwargs.get("layout", "warehouse")).model, env.dfa)
    env.reset(seed=0)
    stations = 0
    for a in velocity_plan(optimal_plan(grid)):
        _, _, term, trunc, info = env.step(a)
        stations += info["progressed"] and "station" in info["labels"]
        if term or trunc:
            break
    assert term and info["accepted"]
    if env_id == "rlaf/WarehouseRobotics-v0":
        assert stations == 2  # the station is revisited
