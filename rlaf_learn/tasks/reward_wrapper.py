"""The product MDP with a reward of your choosing, for any gymnasium agent (e.g. stable-baselines3).

:class:`ProductWrapper` already takes an automaton reward ``f(q, letter, q')``;
a learned reward ``r(s, q, a)`` or the potential form of the ``online`` method
also reads the observation and the action. :class:`ProductRewardWrapper` puts
such a function in place of the product's reward::

    product = ProductWrapper(gym.make("rlaf/WarehouseRobotics-v0"), observation="flat")
    env = ProductRewardWrapper(product, lambda obs, q, a, obs2, q2, letter: model(obs, a))
    stable_baselines3.TD3("MlpPolicy", env).learn(10_000)     # the sb3 extra

The function sees what the agent sees (the product observations before and
after the step, in the wrapper's ``observation`` mode), the DFA states before
and after, the action and the letter the DFA read. Episodes still end as the
product ends them (acceptance, a rejecting sink, the env); ``info`` keeps the
product's own reward as ``product_reward`` beside ``known_reward``, so the
ground truth of DESIGN 5 stays measurable.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from rlaf_learn.tasks.product import ProductWrapper

__all__ = ["ProductRewardWrapper", "StepReward"]

#: ``reward(obs, q, action, next_obs, next_q, letter) -> float``.
StepReward = Callable[[Any, int, Any, Any, int, frozenset[str]], float]


class ProductRewardWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """A :class:`ProductWrapper` whose reward is ``reward(obs, q, a, obs', q', letter)``."""

    def __init__(self, env: ProductWrapper, reward: StepReward) -> None:
        # ``env``, as gymnasium names it when it rebuilds the wrapper stack from the spec.
        if not isinstance(env, ProductWrapper):
            raise TypeError(f"ProductRewardWrapper wraps a ProductWrapper, not {env!r}")
        gym.utils.RecordConstructorArgs.__init__(self, reward=reward)
        gym.Wrapper.__init__(self, env)
        self.product = env
        self.reward_fn = reward
        self._last: tuple[Any, int] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last = (obs, int(info["dfa_state"]))
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._last is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, q = self._last
        obs2, product_reward, terminated, truncated, info = self.env.step(action)
        q2 = int(info["dfa_state"])
        reward = float(self.reward_fn(obs, q, action, obs2, q2, frozenset(info["labels"])))
        info["product_reward"] = product_reward
        self._last = (obs2, q2)
        return obs2, reward, terminated, truncated, info
