"""What determines a training run: :class:`TrainConfig` and its defaults, per env.

A run is one method on one task with one seed (DESIGN 6). Its config nests
the settings of each part beside the code that uses them: the agent's
:class:`~rlaf_learn.agents.q_learning.QConfig`, the :class:`EvalConfig`
here, and the method's own ``Settings``. :func:`resolve` fills in every
per-env default, and ``config.json`` of a run folder holds the result.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlaf_learn.agents.neural_config import DQNConfig, TD3Config
from rlaf_learn.agents.q_learning import MAX_STEPS, QConfig
from rlaf_learn.envs.registry import ENVS, EnvEntry, entry
from rlaf_learn.methods import METHODS, get_method
from rlaf_learn.settings import SettingError, from_json, require_fields, to_json
from rlaf_learn.tasks.task import get_task, is_user_env, portable_fields
from rlaf_spec.errors import RlafError

__all__ = ["AGENTS", "BUDGETS", "DEFAULT_BUDGET", "NEURAL_BUDGET", "SOLVED", "SOLVED_LENGTH",
           "EvalConfig", "MAX_SEED", "TrainConfig", "choose_agent", "neural_methods", "resolve",
           "solved"]

#: The values of ``--agent``.
AGENTS = ("auto", "tabular", "dqn", "td3")
AgentType = Literal["auto", "tabular", "dqn", "td3"]


@dataclass(frozen=True)
class EvalConfig:
    """When and how the greedy policy is evaluated during and after training.

    The evaluation points are fixed env-step counts, the same for every method
    (DESIGN 5.2, a fair clock): every ``eval_every`` env steps up to
    ``dense_until``, then every ``sparse_every``. Env steps are all the steps a
    run takes, its reward data included; the policy is evaluated at the first
    whole batch of the parallel copies at or past each point.

    >>> e = EvalConfig()
    >>> e.next_point(0), e.next_point(640), e.next_point(99_999), e.next_point(100_000)
    (640, 1280, 100000, 106400)
    """

    eval_every: int = 640
    """Env steps between greedy evaluations up to dense_until (the learning curve's points:
    fine enough that no method reaches the criterion at its first evaluation)."""
    dense_until: int = 100_000
    """Env steps up to which evaluations are every eval_every steps."""
    sparse_every: int = 6_400
    """Env steps between greedy evaluations after dense_until."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation during training (ties broken at random)."""
    final_eval_episodes: int = 100
    """Greedy episodes of the final evaluation in summary.json."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "eval_every": (1 <= self.eval_every <= MAX_STEPS, f"must be in [1, {MAX_STEPS}]"),
            "dense_until": (0 <= self.dense_until <= MAX_STEPS,
                            f"must be in [0, {MAX_STEPS}]"),
            "sparse_every": (1 <= self.sparse_every <= MAX_STEPS,
                             f"must be in [1, {MAX_STEPS}]"),
            "eval_episodes": (1 <= self.eval_episodes <= 1_000_000,
                              "must be in [1, 1000000]"),
            "final_eval_episodes": (1 <= self.final_eval_episodes <= 1_000_000,
                                    "must be in [1, 1000000]"),
        })

    def next_point(self, env_steps: int) -> int:
        """The first evaluation point after ``env_steps``."""
        if env_steps < self.dense_until:
            return min((env_steps // self.eval_every + 1) * self.eval_every, self.dense_until)
        k = (env_steps - self.dense_until) // self.sparse_every + 1
        return self.dense_until + k * self.sparse_every


#: The env-step budget of a run when ``steps`` is not given ...
DEFAULT_BUDGET = 1_500_000
#: ... and where an env needs more: chosen so that ``static`` and ``dynamic`` solve each
#: env for any seed (docs/results.md has the evidence). The larger grids: dynamic needed
#: up to 1.9M env steps (28 rounds) on Blind Craftsman's student.
BUDGETS: dict[str, int] = {
    "rlaf/MountainCarCollection-v0": 2_500_000,
    **{f"rlaf/{name}Student-v0": 3_000_000
       for name in ("IronSword", "DungeonQuest", "BlindCraftsman", "BuildingBridge")},
}

#: Greedy success a run must reach to count as solved (for "env steps to 95% success") ...
SOLVED = 0.95
#: ... with greedy episodes no longer than this times the optimum, where it is known.
SOLVED_LENGTH = 1.1


def solved(success: np.ndarray, length: np.ndarray, optimal: float | None) -> np.ndarray:
    """Which evaluations meet the criterion of DESIGN 5.2: success >= 95% at <= 1.1x the
    optimal length (success alone where the optimum, or the lengths, are not known).

    >>> solved(np.array([1.0, 1.0, 0.9]), np.array([12.0, 10.5, 10.0]), 10).tolist()
    [False, True, False]
    """
    ok = np.asarray(success) >= SOLVED
    if optimal and np.size(length) == np.size(success):
        ok &= np.asarray(length) <= SOLVED_LENGTH * float(optimal)
    return ok


#: The budget of a run on the neural route (DQN, TD3), whose env steps cost a gradient
#: update each: 4.7-7.4 minutes of TD3 at the default network size on this 2-core machine for
#: the slowest of the continuous tasks' runs made alone (218-312 updates a second), up to 10
#: with two runs at once (150-192; docs/results.md, "Twelfth runs").
NEURAL_BUDGET = 100_000

#: Largest seed: numpy's seed sequences take any non-negative integer; this keeps seeds
#: printable and JSON-safe.
MAX_SEED = 2**63 - 1


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a training run; ``None`` means the env's default.

    Equal configs give equal ``metrics.csv`` files. :func:`resolve` fills in
    the defaults; ``config.json`` of a run folder holds the resolved config,
    and :meth:`from_json` reads it back (``rlaf train --config``).
    """

    env: str
    """A discrete rlaf environment id, e.g. rlaf/DungeonQuest-v0; or your own env: a
    gymnasium id, package.module:Class, or a name given to register_task (with labeller
    and spec; docs/your-environment.md)."""
    method: str = "dynamic"
    """A name of rlaf_learn.methods.METHODS."""
    spec: str | None = None
    """A .ltl file; None: the env's shipped spec."""
    labeller: str | None = None
    """Your env's labelling function, package.module:function, (env, obs, info) -> set of
    propositions (env is the unwrapped env)."""
    distance_function: str | None = None
    """Your env's distance, package.module:function, (env, prop) -> float, from the env's
    state to the nearest one where prop holds; it replaces the shortest paths of the
    enumerated model (the subtask score's graph distance). None: those shortest paths."""
    state_key: str | None = None
    """What identifies your env's state for the tabular route, package.module:function,
    env -> hashable; None: the observation (a Discrete one)."""
    env_kwargs: str | None = None
    """Keyword arguments of your env, a JSON object, e.g. '{"is_slippery": false}'."""
    seed: int = 0
    """Seeds everything (training, evaluation, reward model)."""
    steps: int | None = None
    """Budget of env steps, the method's own data collection included; None: the env's
    default (1.5M, more on the larger envs)."""
    agent_type: AgentType = field(default="auto", metadata={"flag": "--agent"})
    """Which agent learns: tabular (Q-learning on the product's tables), dqn (a Q-network;
    discrete actions), td3 (Box actions); auto: tabular where the env has a tabular model
    (an rlaf grid, or your env with a Discrete observation or --state-key), else dqn or
    td3 by the action space."""
    agent: QConfig = field(default_factory=QConfig)
    """The tabular Q-learner."""
    dqn: DQNConfig = field(default_factory=DQNConfig, metadata={"prefix": "dqn-"})
    """The DQN agent (--agent dqn)."""
    td3: TD3Config = field(default_factory=TD3Config, metadata={"prefix": "td3-"})
    """The TD3 agent (--agent td3)."""
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    """The greedy evaluations."""
    settings: Any = None
    """The method's own settings (its Settings dataclass); None: its defaults."""
    checkpoint_seconds: float = 30.0
    """Wall time between checkpoints (one is also written at the end and on interrupt)."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "env": (isinstance(self.env, str) and bool(self.env), "must be an env id"),
            "seed": (isinstance(self.seed, int) and 0 <= self.seed <= MAX_SEED,
                     "must be an integer in [0, 2**63 - 1]"),
            "steps": (self.steps is None or 1 <= self.steps <= MAX_STEPS,
                      f"must be in [1, {MAX_STEPS}]"),
            "checkpoint_seconds": (0 < self.checkpoint_seconds <= 1e9, "must be > 0"),
        })
        if self.agent_type not in AGENTS:
            raise SettingError(f"agent_type={self.agent_type!r}: expected one of "
                               + ", ".join(AGENTS))
        cls = get_method(self.method).Settings
        if self.settings is not None and not isinstance(self.settings, cls):
            raise SettingError(f"settings of type {type(self.settings).__name__} do not fit "
                               f"method {self.method!r}, which takes {cls.__name__}")

    @property
    def method_settings(self) -> Any:
        """The method's settings, its defaults where none were given."""
        return self.settings if self.settings is not None else \
            get_method(self.method).Settings()

    def to_json(self) -> dict[str, Any]:
        """The config as a JSON object (``settings`` as the method's settings object)."""
        data = to_json(replace(self, settings=None))
        data["settings"] = to_json(self.method_settings)
        return data

    @classmethod
    def from_json(cls, data: Any, where: str = "config") -> TrainConfig:
        """The config :meth:`to_json` gave; every key, type and value checked."""
        if not isinstance(data, dict):
            raise SettingError(f"{where}: expected a JSON object, got {data!r}")
        data = dict(data)
        settings = data.pop("settings", None)
        config = from_json(cls, data, where)
        if settings is not None:
            kind = get_method(config.method).Settings
            config = replace(config, settings=from_json(kind, settings, f"{where}.settings"))
        return config


def neural_methods() -> list[str]:
    """The methods that run on the neural route (:attr:`Method.neural`), by name."""
    return [m for m, kind in METHODS.items() if kind.neural]


def _env_entry(config: TrainConfig) -> EnvEntry:
    """The registry entry of an rlaf env; for a user's env, one with its step limit, which
    it must have (registered with gymnasium, given to its task, or --max-episode-steps)."""
    if is_user_env(config.env):
        task = get_task(config.env, config.labeller, config.spec, config.distance_function,
                        config.state_key, config.env_kwargs)
        limit = config.agent.max_episode_steps or task.step_limit()
        if limit is None:
            raise RlafError(f"{config.env} has no registered step limit; give "
                            "--max-episode-steps N (the episode length at which to truncate)")
        discrete = config.state_key is not None or task.state_key is not None
        return EnvEntry(config.env, task.env_name, "", limit, discrete, "your env")
    e = entry(config.env)
    given = [f for f in ("labeller", "distance_function", "state_key", "env_kwargs")
             if getattr(config, f) is not None]
    if given:
        raise RlafError(f"--{given[0].replace('_', '-')} is for your own env; {config.env} "
                        "labels its own states (drop the flag)")
    return e


def _spaces(config: TrainConfig) -> tuple[gym.Space[Any], gym.Space[Any]]:
    """The observation and action spaces of the config's env (made once to look)."""
    if is_user_env(config.env):
        env = get_task(config.env, config.labeller, config.spec, config.distance_function,
                       config.state_key, config.env_kwargs).make_env()
    else:
        env = gym.make(config.env)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def _agent_type(config: TrainConfig, e: EnvEntry) -> tuple[AgentType, str]:
    """The route ``--agent`` names, ``auto`` decided and checked against the env; and why."""
    kind = config.agent_type
    if kind == "tabular" or (kind == "auto" and e.discrete):
        if not e.discrete and not is_user_env(config.env):
            raise RlafError(f"{config.env} is continuous: it has no tabular model; train it "
                            "with --agent td3 (or --agent auto); the discrete envs: "
                            + ", ".join(i for i, x in ENVS.items() if x.discrete))
        return "tabular", f"{config.env} has a tabular model"
    obs, act = _spaces(config)
    if kind == "auto" and isinstance(obs, spaces.Discrete):
        # a user's env with a Discrete observation is enumerated
        return "tabular", f"{config.env} has a Discrete observation"
    why = (f"{config.env} has a {type(obs).__name__} observation and {type(act).__name__} "
           "actions")
    if kind == "auto":
        kind = "dqn" if isinstance(act, spaces.Discrete) else "td3"
    assert kind in ("dqn", "td3")
    if kind == "dqn" and not isinstance(act, spaces.Discrete):
        raise RlafError(f"--agent dqn needs Discrete actions; {config.env} has {act}: use "
                        "--agent td3")
    if kind == "td3" and not (isinstance(act, spaces.Box) and act.is_bounded("both")):
        raise RlafError(f"--agent td3 needs bounded Box actions; {config.env} has {act}: use "
                        "--agent dqn")
    return kind, why


def choose_agent(config: TrainConfig) -> str:
    """Which agent a config trains, and why: ``"dqn (--agent auto: ...)"``."""
    kind, why = _agent_type(config, _env_entry(config))
    return kind if config.agent_type != "auto" else f"{kind} (--agent auto: {why})"


def resolve(config: TrainConfig) -> TrainConfig:
    """``config`` with every ``None`` replaced by its default for the env, ``--agent auto``
    decided, and checked.

    Errors say which setting to change; they build the env at most once, to read its
    spaces.
    """
    e = _env_entry(config)  # an unknown id raises, listing the known ones
    config = replace(config, **portable_fields(config.env))  # a registered task's parts
    kind, _ = _agent_type(config, e)
    agent = config.agent
    if agent.max_episode_steps is None:
        agent = replace(agent, max_episode_steps=e.max_episode_steps)
    limit = agent.max_episode_steps
    config = replace(config, agent_type=kind, agent=agent,
                     dqn=replace(config.dqn, max_episode_steps=limit),
                     td3=replace(config.td3, max_episode_steps=limit))
    if kind != "tabular" and config.method not in neural_methods():
        raise RlafError(f"--method {config.method} runs on the tabular route only (it needs "
                        f"the product's tables); with --agent {kind} choose one of "
                        + ", ".join(neural_methods()))
    default = NEURAL_BUDGET if kind != "tabular" else BUDGETS.get(config.env, DEFAULT_BUDGET)
    return replace(config, steps=config.steps or default,
                   settings=config.method_settings.resolve(config.env,
                                                           neural=kind != "tabular"))
