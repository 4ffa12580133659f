"""The neural route of the runner: DQN or TD3 on the product, for envs no table can hold.

A :class:`NeuralRun` is what :func:`rlaf_learn.experiments.train.train` drives
when ``--agent`` is ``dqn`` or ``td3`` (DESIGN 5): the same run folder, the
same fair evaluation clock, the same progress, checkpoint and resume as the
tabular route, with an :class:`~rlaf_learn.agents.off_policy.OffPolicyAgent`
in place of the Q-table. The method's reward
(:meth:`~rlaf_learn.methods.base.Method.neural_reward`: an automaton reward
``f(q, letter, q')``, or ``online``'s potential read off observations; for
``static`` and ``dynamic`` the potential they learn,
:mod:`rlaf_learn.methods.neural_learned`, and every stored reward is relabelled
after each fit) is applied to every stored transition and, for ``crm`` and
``online``, to transitions replayed from every live DFA state.

The agent acts in whole episodes (its ``run`` returns only between them, so
that a checkpoint is exact), so an evaluation point is taken at the end of the
first episode at or past it, and the budget may be passed by part of one
episode. With ``check_every`` (the agent's checked policy), a check runs at the start of
the first chunk at or past each check point, in the evaluation copies of the product with
a generator of its own; its env steps count on the clock beside the method's data (and
the agent's chunk shrinks by as many, so the budget and the evaluation points move by no
more than an episode, as before). The optimal length of a continuous task is not known:
its criterion is the greedy success rate alone (a grid trained by DQN has its optimum).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
import torch

from rlaf_learn.agents.dqn import DQN
from rlaf_learn.agents.off_policy import OffPolicyAgent
from rlaf_learn.agents.q_learning import EpisodeBatch, EvalResult
from rlaf_learn.agents.td3 import TD3
from rlaf_learn.envs.registry import entry
from rlaf_learn.experiments.checkpoint import Checkpoint, restore_rng, rng_state
from rlaf_learn.experiments.config import TrainConfig
from rlaf_learn.experiments.run_state import RunState
from rlaf_learn.methods import get_method
from rlaf_learn.tasks.product import TabularProduct, coverage_start
from rlaf_learn.tasks.solve import optimal_steps
from rlaf_learn.tasks.task import is_user_env, neural_product
from rlaf_spec.errors import RlafError

__all__ = ["EVAL_COPIES", "NeuralRun"]

#: Copies of the product the greedy evaluations run in side by side.
EVAL_COPIES = 10


class NeuralRun(RunState):
    """The neural route's run: the product as a gymnasium env, the method's reward of
    replayed transitions, the DQN or TD3 agent (the shared state in :class:`RunState`)."""

    def __init__(self, config: TrainConfig) -> None:
        super().__init__(config)
        kind = get_method(config.method)
        agent_config = config.dqn if config.agent_type == "dqn" else config.td3
        # crm and online replay counterfactually, and so do the learned potentials here: a
        # potential gives the reward of a move from every DFA state (measured: TD3 with
        # static's potential on IronSwordContinuous solved it after 4,800 agent steps with
        # counterfactual replay, not in 9,600 without).
        if (kind.counterfactual or kind.learned) and not agent_config.counterfactual:
            agent_config = replace(agent_config, counterfactual=True)
        self.agent_config = agent_config
        self.product = self._product()
        # Evaluation episodes run side by side in copies of the product (one network call
        # a step for all); the results are those of one copy run episode by episode.
        self.eval_products = [self._product() for _ in range(EVAL_COPIES)]
        # The checks' resets (the agent's checked policy): a generator of their own, so
        # that checking never changes what the agent or the evaluations draw.
        self.check_rng = np.random.default_rng([config.seed, 3])
        # A learned reward (static, dynamic) or a fixed one (the others).
        self.learner = kind.neural_learner(
            self.product, config.method_settings, gamma=agent_config.gamma, seed=config.seed,
            make_product=self._product, coverage_options=self._coverage_options)
        fn = None if self.learner is not None else kind.neural_reward(
            self.product.dfa, self.product.unwrapped, config.method_settings,
            agent_config.gamma)
        if fn is None and self.learner is None:  # resolve() has checked; a method
            # registered since has not
            raise RlafError(f"--method {config.method} has no reward for the neural route")
        self.reward_fn = fn
        self.first_data = self.learner.min_budget() if self.learner is not None else 0
        # The optimum is known where the env has a model (a grid trained by DQN); the
        # criterion of a continuous task is the success rate alone.
        if not is_user_env(config.env) and entry(config.env).discrete:
            self.optimal = optimal_steps(TabularProduct.from_env(config.env, config.spec))
        self.agent: OffPolicyAgent | None = None
        self.agent_seconds = 0.0

    def _product(self) -> Any:
        c = self.config
        return neural_product(c.env, c.spec, c.labeller, c.distance_function, c.state_key,
                              c.env_kwargs, c.agent.max_episode_steps)

    def _coverage_options(self, q: int) -> dict[str, Any] | None:
        """Reset options of a coverage start: a random point of a shipped env in DFA state
        ``q`` (:func:`~rlaf_learn.tasks.product.coverage_start`); ``None`` for a user's env,
        which starts as it starts (a DFA state drawn at random could contradict its state:
        "has the key" without a key)."""
        if is_user_env(self.config.env):
            return None
        return coverage_start(self.product.dfa, q)

    @property
    def agent_steps(self) -> int:
        return self.agent.env_steps if self.agent else 0

    @property
    def reward_steps(self) -> int:
        """Env steps of the learner's coverage segments (the fixed rewards are computed,
        not learned)."""
        return self.learner.env_steps if self.learner is not None else 0

    @property
    def data_steps(self) -> int:
        # the method's reward data and the checks of the agent's greedy policy
        return self.reward_steps + (self.agent.check_steps if self.agent else 0)

    @property
    def rounds(self) -> int:
        return int(getattr(self.learner, "rounds", 0))

    def start(self) -> None:
        fn = self.learner.start(self.rng) if self.learner is not None else self.reward_fn
        self._make_agent(fn)
        if self.learner is not None:  # the coverage segments' moves, replayed by the agent
            assert self.agent is not None
            self.learner.fill(self.agent.buffer)

    def _make_agent(self, fn: Any) -> None:
        cls = DQN if self.config.agent_type == "dqn" else TD3
        self.agent = cls(self.product, self.agent_config, fn,  # type: ignore[arg-type]
                         self.rng)

    def round_end(self) -> int | None:
        return self.learner.round_end(self.agent_steps) if self.learner is not None else None

    def finished(self) -> bool:
        return self.learner is not None and self.learner.finished(self.evals)

    def update(self) -> None:
        assert self.agent is not None
        if self.learner is None:
            return
        fn = self.learner.update(self.rng)
        if fn is not None:  # every stored reward from the new model (and every replay)
            self.agent.buffer.relabel(fn)

    def train_chunk(self, chunk: int) -> EpisodeBatch:
        assert self.agent is not None
        t0 = time.perf_counter()
        if self.agent.check_due():
            checked = self.agent.check(self.eval_products, self.check_rng)
            chunk = max(1, chunk - int(checked.length.sum()))
        batch = self.agent.run(self.product, chunk)
        self.agent_seconds += time.perf_counter() - t0
        if self.learner is not None:
            self.learner.observe(self.agent.buffer, batch)
        return batch

    def _greedy(self, n: int, rng: np.random.Generator) -> EvalResult:
        assert self.agent is not None
        return self.agent.evaluate(self.eval_products, n, rng)

    def info(self) -> dict[str, Any]:
        assert self.agent is not None
        learned = self.learner.info() if self.learner is not None else {}
        checked = {"check_env_steps": self.agent.check_steps, "checks": self.agent.checks,
                   # the agent env steps of the delivered policy (None: the learned one)
                   "kept_policy_agent_steps": self.agent.kept_at
                   if self.agent.kept is not None else None} \
            if self.agent_config.check_every else {}
        return {"agent": self.config.agent_type, "n_envs": 1,
                "counterfactual": self.agent_config.counterfactual,
                "agent_s": round(self.agent_seconds, 3), "updates": self.agent.n_updates,
                **checked, "reward_env_steps": self.reward_steps,
                "reward_model_s": round(self.learner.reward_seconds, 3)
                if self.learner is not None else 0.0, **learned}

    # ---- checkpoints
    def _save_agent(self) -> tuple[dict[str, Any], dict[str, np.ndarray],
                                   dict[str, torch.Tensor]]:
        assert self.agent is not None
        arrays = {f"agent.{k}": v for k, v in self.agent.arrays().items()}
        state = {"agent_seconds": self.agent_seconds, "agent": self.agent.state(),
                 "check_rng": rng_state(self.check_rng)}
        tensors = self.agent.tensors()
        if self.learner is not None:
            js, m_arrays, m_tensors = self.learner.state()
            state["method"] = js
            arrays |= {f"method.{k}": v for k, v in m_arrays.items()}
            tensors |= {f"method.{k}": v for k, v in m_tensors.items()}
        return state, arrays, tensors

    def _load_agent(self, ck: Checkpoint) -> None:
        a, s = ck.arrays, ck.state
        fn = self.reward_fn
        if self.learner is not None:
            self.learner.load_state(s["method"], {k[7:]: v for k, v in a.items()
                                                  if k.startswith("method.")},
                                    {k[7:]: v for k, v in ck.tensors.items()
                                     if k.startswith("method.")})
            fn = self.learner.reward()
        # Networks and buffer of the right shapes, then their saved values.
        self._make_agent(fn)
        assert self.agent is not None  # its generator is self.rng: load restores both
        self.agent.load(s["agent"], {k[6:]: v for k, v in a.items() if k.startswith("agent.")},
                        {k: v for k, v in ck.tensors.items() if not k.startswith("method.")})
        self.agent_seconds = float(s["agent_seconds"])
        if "check_rng" in s:  # (a checkpoint from before the checks has none)
            self.check_rng = restore_rng(s["check_rng"])
