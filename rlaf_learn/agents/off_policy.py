"""What DQN and TD3 share: settings, the env loop on the product, evaluation, checkpoints.

An :class:`OffPolicyAgent` acts in a :class:`~rlaf_learn.tasks.product.ProductWrapper`
made with ``observation="dict"`` (``{"env": obs, "dfa": q}``), stores every
step in its :class:`~rlaf_learn.agents.replay.ReplayBuffer` with the reward the
method's :data:`~rlaf_learn.agents.replay.RewardFn` gives it, and after
``learning_starts`` env steps makes ``gradient_steps`` updates every
``train_freq`` env steps on mini-batches from the buffer (counterfactual ones
across every live DFA state when ``counterfactual``, as CRM does). The
wrapper's own reward is ignored; its ``info`` gives the labels, whether the DFA
accepted (success) and the ``known`` reward (the true return). A user's task
with a distance function (:class:`~rlaf_learn.tasks.task.UserDistances`) also
gives the distances of each state reached, and the buffer stores them with the
transition (``dist`` for the state left, ``next_dist`` for the state reached).

The greedy policy checked (``check_every``): every so many env steps the agent runs
greedy episodes of its learned policy from the start state (:meth:`OffPolicyAgent.check`)
and keeps a copy of the network that passed; that copy (:attr:`OffPolicyAgent.kept`) is
then the policy it delivers (:attr:`OffPolicyAgent.greedy_net`), until a newer one
passes as well. A greedy policy trained by TD3 from one fixed start can flip between
solving the task and not long after it first solved it (docs/results.md); what the DFA
has seen solve it is kept. Checks change nothing in training: they draw no number from
the agent's generator and store nothing.

Exact resume: :meth:`OffPolicyAgent.run` returns only between episodes, and
every reset seeds the env from the agent's generator, so the agent's arrays,
tensors and generator states (:meth:`~OffPolicyAgent.arrays`,
:meth:`~OffPolicyAgent.tensors`, :meth:`~OffPolicyAgent.state`) are the whole
state of a run: a run restored from them continues the uninterrupted one bit
for bit (CPU torch is deterministic for a fixed number of threads).

An env step that ends the episode because the *env* terminated is told from
one where the DFA accepted or hit a sink by the wrapper's ``info``; where both
happen at once it counts as the DFA's (the wrapper does not say more), which
matters only for counterfactual replay from another DFA state.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from rlaf_learn.agents.neural_config import MAX_BUFFER_BYTES, OffPolicyConfig
from rlaf_learn.agents.observations import ObsParts, obs_parts
from rlaf_learn.agents.q_learning import EpisodeBatch, EvalResult
from rlaf_learn.agents.replay import DfaStepper, ReplayBuffer, RewardFn, encode_letter
from rlaf_learn.tasks.product import ProductWrapper, coverage_start, takes_random_start
from rlaf_learn.tasks.task import DISTANCES_INFO
from rlaf_spec.errors import RlafError

__all__ = ["OffPolicyAgent", "OffPolicyConfig", "flat_optimizer_state", "load_optimizer_state"]

log = logging.getLogger(__name__)


def flat_optimizer_state(name: str, opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """An optimiser's per-parameter state as flat ``name.index.key`` tensors (its
    hyper-parameters come from the settings, so they need no saving)."""
    out = {}
    for i, st in opt.state_dict()["state"].items():
        for k, v in st.items():
            out[f"{name}.{i}.{k}"] = v if isinstance(v, torch.Tensor) else torch.tensor(v)
    return out


def load_optimizer_state(name: str, opt: torch.optim.Optimizer,
                         tensors: dict[str, torch.Tensor]) -> None:
    """Restore what :func:`flat_optimizer_state` gave."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    prefix = name + "."
    for key, v in tensors.items():
        if key.startswith(prefix):
            i, k = key[len(prefix):].split(".", 1)
            state.setdefault(int(i), {})[k] = v.clone()
    opt.load_state_dict({"state": state, "param_groups": opt.state_dict()["param_groups"]})


class OffPolicyAgent:
    """What :class:`~rlaf_learn.agents.dqn.DQN` and :class:`~rlaf_learn.agents.td3.TD3` share.

    Subclasses build their networks in :meth:`_build` and define :meth:`_act`
    (one action for one observation), :meth:`_update` (one gradient update
    on a batch), :meth:`_modules` and :meth:`_optimizers` (what a checkpoint
    holds). ``rng`` is the agent's generator: it seeds the networks once, then
    draws every random number of the run (exploration, mini-batches, env resets).
    """

    def __init__(self, product: ProductWrapper, config: OffPolicyConfig, reward_fn: RewardFn,
                 rng: np.random.Generator) -> None:
        space = product.observation_space
        if not (isinstance(space, spaces.Dict) and set(space.spaces) == {"env", "dfa"}):
            raise RlafError("the neural agents need ProductWrapper(..., observation='dict'); "
                            f"got an observation space {space}")
        limit = config.max_episode_steps or getattr(product.spec, "max_episode_steps", None)
        if limit is None:
            raise RlafError("no episode step limit: set max_episode_steps, or wrap an env "
                            "registered with one")
        self.max_episode_steps: int = int(limit)
        #: The step limit of a training episode (evaluations keep max_episode_steps); set by
        #: the first :meth:`run` (:meth:`_training_limit`).
        self.train_episode_steps: int | None = None
        self.config, self.rng = config, rng
        self.dfa = product.dfa
        self.automaton = DfaStepper(product.dfa)
        self.parts: ObsParts = obs_parts(space["env"])
        self.action_space = product.action_space
        torch.set_num_threads(config.torch_threads)
        self.torch_rng = torch.Generator().manual_seed(int(rng.integers(2**63)))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(rng.integers(2**63)))
            self._build()
        shape, dtype = self._action_storage()
        # A user's distance function: the product reports one distance a proposition.
        self.n_distances = (len(product.get_wrapper_attr("distance_props"))
                            if product.has_wrapper_attr("distance_props") else 0)
        per = 2 * sum(int(np.prod(p.shape, dtype=np.int64)) * p.dtype.itemsize
                      for p in self.parts.parts) + 8 * 5 + 1 + 8 * int(np.prod(shape)) \
            + 2 * 8 * self.n_distances
        if per * config.buffer_size > MAX_BUFFER_BYTES:
            raise RlafError(
                f"buffer_size={config.buffer_size} (--buffer-size) would take "
                f"{per * config.buffer_size / 2**30:.1f} GiB for this observation space "
                f"({per} bytes a transition); the limit is {MAX_BUFFER_BYTES / 2**30:.0f} GiB: "
                f"use at most {MAX_BUFFER_BYTES // per}")
        self.buffer = ReplayBuffer(config.buffer_size, self.parts, shape, dtype,
                                   self.automaton, reward_fn, self.n_distances)
        self.env_steps = 0
        self.n_updates = 0
        self.episodes = 0
        # The checked policy: a copy of the learned one that passed a check (None: none has).
        self.kept: nn.Module | None = None
        self.kept_success = 0.0
        self.kept_at = 0  # agent env steps when it was kept
        self.checks = 0  # check points passed (check_every apart), whether or not kept
        self.check_steps = 0  # env steps of the checks' episodes
        self._checking = False

    # -- subclass hooks --------------------------------------------------------
    def _build(self) -> None:
        raise NotImplementedError

    def _action_storage(self) -> tuple[tuple[int, ...], Any]:
        raise NotImplementedError

    def _act(self, obs: dict[str, np.ndarray], q: int, explore: bool) -> Any:
        raise NotImplementedError

    def _update(self) -> None:
        raise NotImplementedError

    def _modules(self) -> dict[str, nn.Module]:
        raise NotImplementedError

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        raise NotImplementedError

    def _policy_net(self) -> nn.Module:
        """The network the learned greedy policy's actions come from (TD3: the actor or its
        average; DQN: the Q-network)."""
        raise NotImplementedError

    @property
    def greedy_net(self) -> nn.Module:
        """The network of the policy the agent delivers: the kept one once a check has
        passed (not while a check runs), else the learned one."""
        return (self.kept if self.kept is not None and not self._checking
                else self._policy_net())

    # -- acting ------------------------------------------------------------------
    def act(self, obs: Any, explore: bool = False) -> Any:
        """The action for a product observation ``{"env": obs, "dfa": q}`` (greedy unless
        ``explore``; exploration draws from the agent's generator)."""
        return self._act(self.parts.split(obs["env"]), int(obs["dfa"]), explore)

    def _inputs(self, obs: dict[str, np.ndarray], q: np.ndarray
                ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """A batch as network inputs: the MLP features (made in numpy) and the images."""
        x = torch.from_numpy(self.parts.features(obs, q, self.dfa.states))
        return x, {p.path: torch.from_numpy(obs[p.path]) for p in self.parts.images}

    def _input_one(self, obs: dict[str, np.ndarray], q: int
                   ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        return self._inputs({k: v[None] for k, v in obs.items()}, np.array([q]))

    def run(self, product: ProductWrapper, env_steps: int) -> EpisodeBatch:
        """Act, store and learn for whole episodes until at least ``env_steps`` more env
        steps are done; returns the episodes finished (success, length, true return)."""
        c = self.config
        target = self.env_steps + env_steps
        if self.train_episode_steps is None:
            self.train_episode_steps = self._training_limit(product)
        train_limit = self.train_episode_steps
        steps_at, lengths, successes, returns = [], [], [], []
        while self.env_steps < target:
            obs, info = product.reset(seed=int(self.rng.integers(2**31)),
                                      options=self._start_options())
            parts, q = self.parts.split(obs["env"]), int(obs["dfa"])
            dist = info.get(DISTANCES_INFO) if self.n_distances else None
            length, ret, accepted = 0, 0.0, bool(info["accepted"])
            ended = accepted or bool(info["rejected"])
            while not ended:
                random_phase = self.env_steps < c.learning_starts
                a = (self._random_action() if random_phase else self._act(parts, q, True))
                obs2, _, terminated, truncated, info = product.step(a)
                parts2, q2 = self.parts.split(obs2["env"]), int(obs2["dfa"])
                accepted = bool(info["accepted"])
                env_term = terminated and not (accepted or info["rejected"])
                dist2 = info.get(DISTANCES_INFO) if self.n_distances else None
                self.buffer.add(parts, q, a, parts2, q2, encode_letter(self.dfa, info["labels"]),
                                env_term, dist, dist2)
                self.env_steps += 1
                length += 1
                ret += float(info["known_reward"])
                if (self.env_steps >= c.learning_starts
                        and self.env_steps % c.train_freq == 0):
                    for _ in range(c.gradient_steps):
                        self._update()
                        self.n_updates += 1
                ended = terminated or truncated or length >= train_limit
                parts, q, dist = parts2, q2, dist2
            self.episodes += 1
            steps_at.append(self.env_steps)
            lengths.append(length)
            successes.append(accepted)
            returns.append(ret)
        return EpisodeBatch(np.array(steps_at, np.int64), np.array(lengths, np.int64),
                            np.array(successes, bool), np.array(returns, np.float64))

    def _random_action(self) -> Any:
        raise NotImplementedError

    def _training_limit(self, product: ProductWrapper) -> int:
        """The config's train_episode_steps where training episodes begin at coverage starts
        the env takes (:func:`takes_random_start`), else max_episode_steps: an episode from
        the env's own start needs room for the whole task."""
        short = min(self.max_episode_steps, self.config.train_episode_steps
                    or self.max_episode_steps)
        if short == self.max_episode_steps or not self.config.coverage_starts:
            return self.max_episode_steps
        if takes_random_start(product.env):
            return short
        spec = getattr(product.env, "spec", None)
        log.warning("%s ignores the random_start reset option, so every training episode "
                    "starts at its own start: they run to its step limit (%d), not to "
                    "train_episode_steps (%d), which is for random starts",
                    getattr(spec, "id", None) or type(product.env.unwrapped).__name__,
                    self.max_episode_steps, short)
        return self.max_episode_steps

    def _start_options(self) -> dict[str, Any] | None:
        """The reset options of a training episode: with ``coverage_starts``, a random
        point of the env and a random live DFA state (:func:`coverage_start`)."""
        if not self.config.coverage_starts:
            return None
        live = self.automaton.live
        return coverage_start(self.automaton.dfa, int(live[self.rng.integers(live.size)]))

    def _greedy_batch(self, obs: dict[str, np.ndarray], q: np.ndarray) -> list[Any]:
        """The greedy actions of a batch of observation parts and DFA states."""
        raise NotImplementedError

    def evaluate(self, product: ProductWrapper | Sequence[ProductWrapper], n_episodes: int,
                 rng: np.random.Generator) -> EvalResult:
        """Greedy episodes from the start state (resets seeded from ``rng``, not the agent's).

        Given several copies of the product, episodes run side by side, one network call
        a step for all of them; the results are those of one copy, episode by episode
        (each episode has its own reset seed, drawn in order).
        """
        envs = [product] if isinstance(product, gym.Env) else list(product)
        seeds = [int(rng.integers(2**31)) for _ in range(n_episodes)]
        success = np.zeros(n_episodes, bool)
        length = np.zeros(n_episodes, np.int64)
        ret = np.zeros(n_episodes, np.float64)
        running: dict[int, tuple[int, Any]] = {}  # env index -> (episode, observation)
        nxt = 0
        while running or nxt < n_episodes:
            for e in range(len(envs)):
                while e not in running and nxt < n_episodes:
                    obs, info = envs[e].reset(seed=seeds[nxt])
                    success[nxt] = bool(info["accepted"])
                    if not (info["accepted"] or info["rejected"]):
                        running[e] = (nxt, obs)
                    nxt += 1
            if not running:
                break
            order = sorted(running)
            split = [self.parts.split(running[e][1]["env"]) for e in order]
            batch = {k: np.stack([o[k] for o in split]) for k in split[0]}
            q = np.array([int(running[e][1]["dfa"]) for e in order], np.int64)
            for e, a in zip(order, self._greedy_batch(batch, q), strict=True):
                i = running[e][0]
                obs, _, terminated, truncated, info = envs[e].step(a)
                length[i] += 1
                ret[i] += float(info["known_reward"])
                success[i] = bool(info["accepted"])
                if terminated or truncated or length[i] >= self.max_episode_steps:
                    del running[e]
                else:
                    running[e] = (i, obs)
        return EvalResult(success, length, ret)

    # -- the checked policy ------------------------------------------------------
    def check_due(self) -> bool:
        """Whether the agent's env steps have reached its next check point."""
        every = self.config.check_every
        return every > 0 and self.env_steps >= (self.checks + 1) * every

    def check(self, product: ProductWrapper | Sequence[ProductWrapper],
              rng: np.random.Generator) -> EvalResult:
        """``check_episodes`` greedy episodes of the learned policy from the start state
        (resets seeded from ``rng``); its network is kept when their success rate is
        above 0 and at least the kept one's. Their env steps add to :attr:`check_steps`."""
        self._checking = True
        try:
            ev = self.evaluate(product, self.config.check_episodes, rng)
        finally:
            self._checking = False
        self.checks = self.env_steps // max(1, self.config.check_every)
        self.check_steps += int(ev.length.sum())
        if ev.success_rate > 0 and ev.success_rate >= self.kept_success:
            learned = self._policy_net()
            if self.kept is None:
                self.kept = copy.deepcopy(learned).requires_grad_(False)
            else:
                self.kept.load_state_dict(learned.state_dict())
            self.kept_success, self.kept_at = ev.success_rate, self.env_steps
        return ev

    # -- checkpoints -------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """Counters and the generator state, JSON-able."""
        return {"rng": dict(self.rng.bit_generator.state), "env_steps": self.env_steps,
                "n_updates": self.n_updates, "episodes": self.episodes,
                "checks": self.checks, "check_steps": self.check_steps,
                "kept_success": self.kept_success, "kept_at": self.kept_at}

    def _saved_modules(self) -> dict[str, nn.Module]:
        """The networks a checkpoint holds: the subclass's and the kept one."""
        return self._modules() | ({"kept": self.kept} if self.kept is not None else {})

    def arrays(self) -> dict[str, np.ndarray]:
        """The replay buffer as named numpy arrays."""
        return {f"replay.{k}": v for k, v in self.buffer.arrays().items()}

    def tensors(self) -> dict[str, torch.Tensor]:
        """Networks, optimiser states and the torch generator, as flat named tensors."""
        out: dict[str, torch.Tensor] = {"torch_rng": self.torch_rng.get_state()}
        for name, module in self._saved_modules().items():
            out |= {f"{name}.{k}": v.detach().clone() for k, v in module.state_dict().items()}
        for name, opt in self._optimizers().items():
            out |= flat_optimizer_state(f"opt_{name}", opt)
        return out

    def load(self, state: dict[str, Any], arrays: dict[str, np.ndarray],
             tensors: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`state`, :meth:`arrays` and :meth:`tensors` gave."""
        self.rng.bit_generator.state = state["rng"]
        self.env_steps, self.n_updates = int(state["env_steps"]), int(state["n_updates"])
        self.episodes = int(state["episodes"])
        # (a checkpoint from before the checks has none of these)
        self.checks = int(state.get("checks", 0))
        self.check_steps = int(state.get("check_steps", 0))
        self.kept_success = float(state.get("kept_success", 0.0))
        self.kept_at = int(state.get("kept_at", 0))
        self.kept = (copy.deepcopy(self._policy_net()).requires_grad_(False)
                     if any(k.startswith("kept.") for k in tensors) else None)
        self.buffer.load_arrays({k[len("replay."):]: v for k, v in arrays.items()
                                 if k.startswith("replay.")})
        self.torch_rng.set_state(tensors["torch_rng"])
        for name, module in self._saved_modules().items():
            prefix = name + "."
            module.load_state_dict({k[len(prefix):]: v for k, v in tensors.items()
                                    if k.startswith(prefix)})
        for name, opt in self._optimizers().items():
            load_optimizer_state(f"opt_{name}", opt, tensors)
