"""ProductRewardWrapper: the product MDP with a reward of (obs, q, a, obs', q'), for SB3."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlaf_learn  # noqa: F401  (registers the environments)
from rlaf_learn.tasks.product import ProductWrapper
from rlaf_learn.tasks.reward_wrapper import ProductRewardWrapper
from rlaf_spec.errors import RlafError

ENV = "rlaf/BuildingBridgeContinuous-v0"


def shaped(obs: Any, q: int, action: Any, obs2: Any, q2: int, letter: frozenset[str]) -> float:
    """A reward that reads every argument: the x move, the DFA move, the action's size."""
    x, x2 = (obs["env"], obs2["env"]) if isinstance(obs, dict) else (obs, obs2)
    return float(x2[0] - x[0]) + 2.0 * (q2 != q) - 0.01 * float(np.sum(np.square(action)))


def make(mode: str = "flat") -> ProductRewardWrapper:
    return ProductRewardWrapper(ProductWrapper(gym.make(ENV), observation=mode), shaped)


@pytest.mark.parametrize("mode", ["flat", "dict"])
def test_check_env(mode: str) -> None:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*different from the unwrapped")
        check_env(make(mode), skip_render_check=True)


def test_reward_is_the_function_of_the_step_and_info_keeps_the_product_reward() -> None:
    env = make()
    obs, info = env.reset(seed=3)
    q = info["dfa_state"]
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        obs2, r, terminated, truncated, info = env.step(a)
        assert r == shaped(obs, q, a, obs2, info["dfa_state"], frozenset(info["labels"]))
        assert info["product_reward"] == info["known_reward"]  # the product's default
        obs, q = obs2, info["dfa_state"]
        if terminated or truncated:
            break
    with pytest.raises(gym.error.ResetNeeded):
        make().step(np.zeros(2, np.float32))


def test_stable_baselines3_td3_trains_on_it() -> None:
    try:
        from stable_baselines3 import TD3
        from stable_baselines3.common.env_checker import check_env as sb3_check_env
    except ImportError as exc:
        pytest.skip(f"stable-baselines3 is not installed (the sb3 extra): {exc}")
    env = make()
    sb3_check_env(env)
    model = TD3("MlpPolicy", env, learning_starts=100, batch_size=32, buffer_size=1_000,
                policy_kwargs={"net_arch": [32, 32]}, seed=0, device="cpu", verbose=0)
    model.learn(300)
    assert model.num_timesteps == 300 and model._n_updates > 0
    # Every reward SB3 stored is the wrapper's function of the stored step; the DFA
    # states are the one-hot tail of the flat observation.
    buf = model.replay_buffer
    assert buf is not None
    n_q = env.product.dfa.states
    obs, nxt = buf.observations[:300, 0], buf.next_observations[:300, 0]
    act = env.product.action_space.low + (buf.actions[:300, 0] + 1) / 2 * (
        env.product.action_space.high - env.product.action_space.low)
    q, q2 = obs[:, -n_q:].argmax(axis=1), nxt[:, -n_q:].argmax(axis=1)
    expected = [shaped(o, int(a), u, o2, int(b), frozenset())
                for o, a, u, o2, b in zip(obs, q, act, nxt, q2, strict=True)]
    assert np.allclose(buf.rewards[:300, 0], expected, atol=1e-5)


@pytest.mark.parametrize("mode", ["dict", "flat"])
def test_step_reward_is_the_neural_routes_reward_of_the_step(mode: str) -> None:
    from rlaf_learn.agents.replay import Transitions, encode_letter
    from rlaf_learn.methods import get_method, step_reward
    from rlaf_learn.methods.online import OnlineSettings

    product = ProductWrapper(gym.make(ENV), observation=mode)
    env = ProductRewardWrapper(product, step_reward("online", product))
    settings = OnlineSettings()  # the defaults step_reward uses: the graph distance
    fn = get_method("online").neural_reward(product.dfa, product.unwrapped, settings, 0.99)
    assert fn is not None
    obs, info = env.reset(seed=0)
    q = info["dfa_state"]
    for a in ([-1.0, -1.0], [0.0, -1.0], [1.0, 1.0]):
        obs2, r, *_, info = env.step(np.array(a, np.float32))
        x, x2 = (obs["env"], obs2["env"]) if mode == "dict" else (obs[:2], obs2[:2])
        t = Transitions({"": x[None]}, np.array([q]), np.array([a]), {"": x2[None]},
                        np.array([info["dfa_state"]]),
                        np.array([encode_letter(product.dfa, info["labels"])]),
                        np.array([False]), np.array([False]), np.array([np.nan]))
        assert r == pytest.approx(float(fn(t)[0]))
        obs, q = obs2, info["dfa_state"]
    # Moving towards the nearest first subgoal (wood, up and left) beats moving away.
    first, _ = env.reset(seed=0)
    towards = env.step(np.array([-1.0, -1.0], np.float32))[1]
    env.reset(seed=0)
    away = env.step(np.array([1.0, 1.0], np.float32))[1]
    assert towards > away
    with pytest.raises(RlafError, match="it is learned during an rlaf run .* choose one of "
                       "known, shaping, rm, crm, lpopl, online$"):
        step_reward("static", product)
    with pytest.raises(RlafError, match="it needs the tabular route"):
        step_reward("static-pref", product)


def test_sb3_sac_trains_on_the_online_potential() -> None:
    try:
        from stable_baselines3 import SAC
    except ImportError as exc:
        pytest.skip(f"stable-baselines3 is not installed (the sb3 extra): {exc}")
    from rlaf_learn.methods import step_reward

    product = ProductWrapper(gym.make(ENV), observation="dict")
    env = ProductRewardWrapper(product, step_reward("online", product))
    model = SAC("MultiInputPolicy", env, learning_starts=100, batch_size=32, buffer_size=1_000,
                policy_kwargs={"net_arch": [32, 32]}, seed=0, device="cpu", verbose=0)
    model.learn(300)
    assert model.num_timesteps == 300 and model._n_updates > 0
