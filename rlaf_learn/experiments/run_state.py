"""What a training run keeps on either route: :class:`RunState`, the base of both.

The runner (:mod:`rlaf_learn.experiments.train`) drives one loop for the
tabular route (``train._Run``: Q-learning on the product's tables) and the
neural one (:class:`rlaf_learn.experiments.neural.NeuralRun`: DQN or TD3).
Both keep the same things beside their agent, here: the two generators (one
for training, one for evaluation, so evaluating more or less often never
changes what the agent learns), the log of training episodes, the greedy
evaluations and the times; and both check their checkpoint in one way. A
route adds its agent through the hooks at the end of the class.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rlaf_learn.agents.q_learning import EpisodeBatch, EvalResult
from rlaf_learn.experiments.checkpoint import Checkpoint, restore_rng, rng_state, save_checkpoint
from rlaf_learn.experiments.config import TrainConfig
from rlaf_learn.experiments.episode_log import EpisodeLog
from rlaf_spec.errors import RlafError

if TYPE_CHECKING:
    import torch

__all__ = ["RunState"]


class RunState:
    """The mutable state of one run that both routes share, checkpointable as a whole."""

    #: The optimal episode length where the env's model gives it (the criterion's length).
    optimal: int | None = None
    #: Env steps the method spends on reward data before the agent's first batch of
    #: ``first_batch`` steps (the parallel copies' one step each on the tabular route).
    first_data: int = 0
    first_batch: int = 1

    def __init__(self, config: TrainConfig) -> None:
        self.config = config
        self.rng = np.random.default_rng([config.seed, 0])
        self.eval_rng = np.random.default_rng([config.seed, 1])
        self.log = EpisodeLog()
        self.evals: list[dict[str, float]] = []
        self.wall = 0.0
        self.eval_seconds = 0.0
        self.done = False

    def check_budget(self) -> None:
        """Refuse a budget (``--steps``) that leaves a new run's agent no training: the
        method's reward data and the agent's first batch do not fit in it."""
        steps, data, batch = self.config.steps, self.first_data, self.first_batch
        need = data + batch
        if steps is None or steps >= need:
            return
        why = (f"it spends {data} env steps on reward data before the agent's first "
               + (f"batch of {batch}" if batch > 1 else "step") if data else
               f"one batch of the {batch} parallel copies is {batch} steps")
        raise RlafError(f"--steps {steps} is too small to train and evaluate "
                        f"{self.config.method}: {why}; use --steps {need} or more")

    @property
    def env_steps(self) -> int:
        """All env steps of the run: the agent's and those outside its training episodes."""
        return self.agent_steps + self.data_steps

    def evaluate(self, round_end: bool) -> dict[str, float]:
        """A greedy evaluation now, appended to :attr:`evals` (a row of eval.csv)."""
        t0 = time.perf_counter()
        ev = self._greedy(self.config.evaluation.eval_episodes, self.eval_rng)
        self.eval_seconds += time.perf_counter() - t0
        row = {"env_steps": self.env_steps, "wall_s": round(self.wall, 3),
               "success_rate": ev.success_rate, "mean_length": ev.mean_length,
               "mean_true_return": ev.mean_true_return, "round_end": int(round_end)}
        self.evals.append(row)
        return row

    def final_evaluation(self) -> EvalResult:
        """The evaluation of summary.json, with its own generator."""
        return self._greedy(self.config.evaluation.final_eval_episodes,
                            np.random.default_rng([self.config.seed, 2]))

    # ---- checkpoints
    def save(self, out_dir: Path) -> None:
        """Write the whole run to ``out_dir``'s checkpoint."""
        state, arrays, tensors = self._save_agent()
        arrays.update({f"log.{k}": v for k, v in self.log.arrays().items()})
        state.update({"rng": rng_state(self.rng), "eval_rng": rng_state(self.eval_rng),
                      "evals": self.evals, "wall": self.wall,
                      "eval_seconds": self.eval_seconds, "done": self.done})
        save_checkpoint(out_dir, state, arrays, tensors)

    def load(self, ck: Checkpoint) -> None:
        """Restore what :meth:`save` wrote (this state first: the agent may draw on
        :attr:`rng` as it is rebuilt)."""
        a, s = ck.arrays, ck.state
        log_arrays = {k[4:]: v for k, v in a.items() if k.startswith("log.")}
        if len({np.shape(v) for v in log_arrays.values()}) > 1:
            raise ValueError("the episode log's columns differ in length")
        self.log = EpisodeLog.from_arrays(log_arrays)
        self.rng, self.eval_rng = restore_rng(s["rng"]), restore_rng(s["eval_rng"])
        self.evals = list(s["evals"])
        self.wall, self.eval_seconds = float(s["wall"]), float(s["eval_seconds"])
        self.done = bool(s["done"])
        self._load_agent(ck)

    # ---- what a route adds
    @property
    def agent_steps(self) -> int:
        """Env steps of the agent."""
        raise NotImplementedError

    @property
    def data_steps(self) -> int:
        """Env steps outside the agent's training episodes: the method's own data
        collection (and, on the neural route, the checks of the agent's greedy policy)."""
        raise NotImplementedError

    @property
    def rounds(self) -> int:
        """Reward updates so far."""
        return 0

    def start(self) -> None:
        """Make the agent and give it the method's first reward."""
        raise NotImplementedError

    def round_end(self) -> int | None:
        """The agent steps at which the method next updates its reward (None: never)."""
        return None

    def finished(self) -> bool:
        """Whether the method has seen enough, before the budget."""
        return False

    def update(self) -> None:
        """The end of a round: the method may change the agent's reward."""

    def train_chunk(self, chunk: int) -> EpisodeBatch:
        """At least ``chunk`` more agent steps; the episodes that finished."""
        raise NotImplementedError

    def info(self) -> dict[str, Any]:
        """What the summary says of the agent and the method."""
        raise NotImplementedError

    def _greedy(self, n: int, rng: np.random.Generator) -> EvalResult:
        """``n`` greedy episodes from the start state, resets seeded from ``rng``."""
        raise NotImplementedError

    def _save_agent(self) -> tuple[dict[str, Any], dict[str, np.ndarray],
                                   dict[str, torch.Tensor]]:
        """The agent's and the method's part of a checkpoint: ``(json, arrays, tensors)``."""
        raise NotImplementedError

    def _load_agent(self, ck: Checkpoint) -> None:
        """Restore what :meth:`_save_agent` gave."""
        raise NotImplementedError
