"""What a training method is: its reward, its settings, when the reward changes.

Every method trains the same agent (:class:`~rlaf_learn.agents.q_learning.QLearner`)
through the same runner (:func:`rlaf_learn.experiments.train.train`); a method only says

- which :class:`~rlaf_learn.agents.q_learning.RewardTable` the agent learns from
  (:meth:`Method.start`), spending env steps of its own if it collects data,
- whether it changes that table at the end of rounds of agent steps
  (:meth:`Method.round_end`, :meth:`Method.update`) and when it has seen enough
  (:meth:`Method.finished`),
- whether each real transition is replayed for every DFA state
  (:attr:`Method.counterfactual`),
- which settings it takes: a frozen dataclass, :attr:`Method.Settings`, declared
  beside the method, from which the CLI makes its flags,
- whether it also runs on the neural route (DQN, TD3: :mod:`rlaf_learn.experiments.neural`),
  where there is no table (:meth:`Method.neural_reward`; a method whose reward is a
  function of the DFA step alone gives it as :meth:`Method.automaton_reward`; one that
  learns it from data, as :meth:`Method.neural_learner`).

Methods are looked up by name in :data:`METHODS`; :func:`register_method`
adds one without touching the runner or the CLI.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np

from rlaf_learn.agents.observations import obs_parts
from rlaf_learn.agents.q_learning import Observer, QLearner, RewardTable
from rlaf_learn.agents.replay import RewardFn, Transitions, encode_letter, letter_reward
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec import DFA
from rlaf_spec.errors import RlafError

if TYPE_CHECKING:
    import torch

__all__ = ["METHODS", "Method", "NoSettings", "get_method", "register_method", "step_reward"]


@dataclass(frozen=True)
class NoSettings:
    """The settings of a method that has none."""

    def resolve(self, env_id: str, neural: bool = False) -> NoSettings:
        """These settings with every per-env default (``None``) filled in for ``env_id``
        (and for the neural route where ``neural``)."""
        return self


class Method:
    """Base of the methods: a fixed reward, no data of its own, no rounds.

    Subclasses set :attr:`name`, :attr:`summary` and (if they take any)
    :attr:`Settings`, override :meth:`start` and, for a changing reward,
    :meth:`update` and :meth:`finished`. State that a checkpoint must keep
    goes through :meth:`state` / :meth:`load_state` (JSON, numpy arrays,
    torch tensors).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    #: The settings dataclass of this method (its fields become CLI flags).
    Settings: ClassVar[type[Any]] = NoSettings
    #: Replay each transition for every DFA state by default (``crm``).
    counterfactual: ClassVar[bool] = False
    #: The reward is learned from the DFA's preferences (RLAF), not given.
    learned: ClassVar[bool] = False
    #: The method also runs on the neural route (it has a :meth:`neural_reward`).
    neural: ClassVar[bool] = False

    def __init__(self, product: TabularProduct, settings: Any, *, gamma: float,
                 seed: int) -> None:
        self.product, self.settings = product, settings
        self.gamma, self.seed = gamma, seed
        #: Env steps the method spent collecting its own data.
        self.env_steps = 0
        #: Wall time spent on reward learning (rollouts, scoring, fitting).
        self.reward_seconds = 0.0
        #: Agent steps between :meth:`update` calls; ``None``: the reward never changes.
        self.round_steps: int | None = None
        #: Sees every step of the agent (:meth:`QLearner.run`'s observer); ``None``: no need.
        self.observer: Observer | None = None
        #: The agent's Q-values before any update (0: every untried action looks as good
        #: as an unpunished one).
        self.q_init = 0.0

    @classmethod
    def neural_reward(cls, dfa: DFA, env: gym.Env[Any, Any], settings: Any, gamma: float
                      ) -> RewardFn | None:
        """The method's reward on the neural route, for the replayed transitions of a
        product of ``env`` (unwrapped: the env itself) and ``dfa``; by default its
        :meth:`automaton_reward`; ``None``: the method runs on the tabular route only."""
        fn = cls.automaton_reward(dfa, gamma)
        return None if fn is None else letter_reward(dfa, fn)

    @classmethod
    def neural_learner(cls, product: gym.Env[Any, Any], settings: Any, *, gamma: float,
                       seed: int, make_product: Callable[[], gym.Env[Any, Any]],
                       coverage_options: Callable[[int], dict[str, Any] | None]) -> Any:
        """A reward learned from data on the neural route (a
        :class:`~rlaf_learn.methods.neural_learned.NeuralLearner`, which imports torch), for
        the run's product env ``product``; ``None`` (the default): the method's reward is
        the fixed :meth:`neural_reward`."""
        return None

    @classmethod
    def automaton_reward(cls, dfa: DFA, gamma: float
                         ) -> Callable[[int, Collection[str], int], float] | None:
        """The method's reward as ``f(q, letter, q')`` of the DFA step alone, which the
        neural route applies to replayed transitions (for a method with :attr:`neural`);
        ``None``: the method needs the tabular model (it runs on the tabular route only)."""
        return None

    def start(self, rng: np.random.Generator) -> RewardTable:
        """The reward the agent starts with (may collect data and learn)."""
        raise NotImplementedError

    def update(self, learner: QLearner, rng: np.random.Generator) -> RewardTable | None:
        """Called at the end of each round (:meth:`round_end`); a new table or ``None``."""
        return None

    def round_end(self, agent_steps: int) -> int | None:
        """The agent steps after ``agent_steps`` at which :meth:`update` is next called
        (every :attr:`round_steps` by default); ``None``: never. A pure function of
        ``agent_steps``, so that a resumed run keeps the same rounds."""
        r = self.round_steps
        return None if r is None else (agent_steps // r + 1) * r

    def restore_table(self, table: RewardTable) -> RewardTable:
        """The table a resumed agent learns from, given the one its checkpoint saved (a
        method whose tables carry more than arrays, e.g. a transfer prior, adds it back)."""
        return table

    def finished(self, evals: list[dict[str, float]]) -> bool:
        """Whether to stop before the budget, given the greedy evaluations so far."""
        return False

    def min_budget(self) -> int:
        """Env steps the method needs before the agent can take one step."""
        return 0

    def info(self) -> dict[str, Any]:
        """What the run's summary reports about the method."""
        return {}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        """``(json, arrays, tensors)`` to restore the method from a checkpoint."""
        return {"env_steps": self.env_steps, "reward_seconds": self.reward_seconds}, {}, {}

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`state` gave."""
        self.env_steps = int(js["env_steps"])
        self.reward_seconds = float(js["reward_seconds"])


#: Every method, by its ``--method`` name, in the order they were registered.
METHODS: dict[str, type[Method]] = {}


def register_method(cls: type[Method]) -> type[Method]:
    """Class decorator: make ``cls`` available as ``--method cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    METHODS[cls.name] = cls
    return cls


def get_method(name: str) -> type[Method]:
    """The method called ``name``; an unknown one raises an error listing the known names."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        close = difflib.get_close_matches(str(name), METHODS, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise RlafError(f"unknown method {name!r}; {hint}choose one of "
                        + ", ".join(METHODS)) from None


def step_reward(method: str, product: Any, settings: Any = None, gamma: float = 0.99
                ) -> Callable[[Any, int, Any, Any, int, frozenset[str]], float]:
    """A method's neural-route reward as a function of one step of ``product``, for
    :class:`~rlaf_learn.tasks.reward_wrapper.ProductRewardWrapper` (any gymnasium agent,
    e.g. stable-baselines3, then trains on it).

    ``product`` is a :class:`~rlaf_learn.tasks.product.ProductWrapper` with
    ``observation="dict"``, or ``"flat"`` over a ``Box`` env observation;
    ``settings``: the method's (its defaults if ``None``).
    """
    kind = get_method(method)
    dfa = product.dfa
    fn = kind.neural_reward(dfa, product.unwrapped, settings or kind.Settings(), gamma)
    if fn is None:
        fixed = [m for m, k in METHODS.items() if k.neural and k.neural_reward(
            dfa, product.unwrapped, k.Settings(), gamma) is not None]
        where = ("is learned during an rlaf run (rlaf train --agent dqn|td3)" if kind.neural
                 else "needs the tabular route")
        raise RlafError(f"method {method!r} has no fixed reward: it {where}; for a gymnasium "
                        "agent choose one of " + ", ".join(fixed))
    mode = product.observation_mode
    if mode == "dict":
        parts = obs_parts(product.observation_space["env"])

        def env_part(obs: Any) -> dict[str, np.ndarray]:
            return {k: v[None] for k, v in parts.split(obs["env"]).items()}
    elif mode == "flat":
        def env_part(obs: Any) -> dict[str, np.ndarray]:
            return {"": np.asarray(obs, dtype=np.float32)[None, :-dfa.states]}
    else:
        raise RlafError(f"step_reward needs a ProductWrapper with observation 'dict' or "
                        f"'flat', not {mode!r}")

    def reward(obs: Any, q: int, action: Any, obs2: Any, q2: int,
               letter: frozenset[str]) -> float:
        t = Transitions(env_part(obs), np.array([q]), np.asarray(action)[None], env_part(obs2),
                        np.array([q2]), np.array([encode_letter(dfa, letter)]),
                        np.array([False]), np.array([False]), np.array([np.nan]))
        return float(fn(t)[0])

    return reward
