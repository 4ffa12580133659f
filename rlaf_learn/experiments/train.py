"""The experiment runner: one loop for every method and both routes, a run folder per run.

:func:`train` builds the product MDP of an env and its spec, asks the method
(:mod:`rlaf_learn.methods`) for its reward, trains the agent in chunks,
evaluates the greedy policy at the fair clock's points, lets the method re-fit
its reward between rounds, and writes the run folder (DESIGN 6). The agent is
vectorised tabular Q-learning (:mod:`rlaf_learn.agents.q_learning`) on the
tabular route, or DQN / TD3 on the neural route (:mod:`rlaf_learn.experiments.neural`,
``--agent``); both routes' runs have one interface, which :func:`_loop` drives.
The run folder:

- ``config.json``: the :class:`TrainConfig`, with every default filled in,
- ``metrics.csv``: one row per finished training episode
  (``env_steps, episode, length, success, true_return``),
- ``eval.csv``: the greedy evaluations (``env_steps, wall_s, success_rate,
  mean_length, mean_true_return, round_end``),
- ``summary.json``: the final greedy evaluation and the run's cost,
- ``learning_curve.png``: success and episode length against env steps,
- ``checkpoint/``: the whole state (:mod:`rlaf_learn.experiments.checkpoint`);
  :func:`resume` continues from it and gives what an uninterrupted run gives.
- ``.rlaf.lock``: held while a run trains or resumes, so a second one refuses.

A folder is only ever used for one run: :func:`train` into a folder that
holds the same run resumes it (or, finished, leaves it), and refuses another
run, a damaged one or files it did not write unless ``overwrite``, which
deletes rlaf's own files and nothing else (docs/training.md has the table).

A run seeds in one place (:class:`~rlaf_learn.experiments.run_state.RunState`, which
both routes' runs extend): one ``numpy`` generator from ``config.seed`` for
training, one for evaluation, so evaluating more or less often never changes
what the agent learns.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rlaf_learn.agents.q_learning import EpisodeBatch, EvalResult, QLearner, RewardTable, evaluate
from rlaf_learn.experiments.checkpoint import (
    CHECKPOINT_DIR,
    Checkpoint,
    damaged,
    has_checkpoint,
    load_checkpoint,
)
from rlaf_learn.experiments.config import BUDGETS, EvalConfig, TrainConfig, resolve
from rlaf_learn.experiments.config import solved as solved_points
from rlaf_learn.experiments.learning_curve import plot_learning_curve
from rlaf_learn.experiments.run_files import lock_folder, make_folder, write_csv, write_json
from rlaf_learn.experiments.run_folder import (
    CONFIG_FILE,
    CURVE_FILE,
    EVAL_FILE,
    METRICS_FILE,
    SUMMARY_FILE,
    claim,
    read_run_config,
    read_summary,
    refuse_foreign,
    sweep,
)
from rlaf_learn.experiments.run_state import RunState
from rlaf_learn.methods import Method, get_method
from rlaf_learn.tasks.product import TabularProduct
from rlaf_learn.tasks.solve import check_labels, optimal_steps
from rlaf_learn.tasks.task import check_method, tabular_product
from rlaf_spec.errors import RlafError

# TrainConfig and its defaults are defined in experiments.config and used from here too.
__all__ = ["BUDGETS", "EvalConfig", "Progress", "TrainConfig", "TrainingInterrupted",
           "resolve", "resume", "train"]

log = logging.getLogger(__name__)



def _check_spec(product: TabularProduct, config: TrainConfig) -> None:
    """The spec must speak about the env's propositions, and its task be possible there."""
    check_labels(product, config.env, config.spec)
    if optimal_steps(product) is None:
        where = config.spec or "the default spec"
        raise RlafError(f"the task of {where} cannot be completed in {config.env}: no "
                        "accepting product state is reachable; check the spec")


@dataclass(frozen=True)
class Progress:
    """What the runner reports after each chunk (for a progress bar or a log line)."""

    env_steps: int
    budget: int
    episodes: int
    train_success: float
    train_length: float
    eval_success: float
    eval_length: float
    rounds: int


if TYPE_CHECKING:
    import torch


class TrainingInterrupted(Exception):
    """Training stopped on request; the checkpoint in :attr:`out_dir` resumes it."""

    def __init__(self, out_dir: Path, env_steps: int) -> None:
        super().__init__(f"interrupted at {env_steps} env steps; checkpoint in {out_dir}")
        self.out_dir, self.env_steps = out_dir, env_steps


def _check_learner(learner: QLearner) -> None:
    """A checkpoint whose checksums pass may still have been written by hand: the learner's
    state must be one that Q-learning could have reached."""
    n_states = learner.q.shape[0]
    limit = learner.max_episode_steps or 0
    ok = (np.isfinite(learner.q).all()
          and learner.ep_length.shape == learner.ep_return.shape == learner.pos.shape
          and ((learner.pos >= 0) & (learner.pos < n_states)).all()
          and ((learner.ep_length >= 0) & (learner.ep_length <= limit)).all()
          and np.isfinite(learner.ep_return).all() and learner.env_steps >= 0)
    if not ok:
        raise ValueError("the learner's arrays hold values Q-learning never reaches")


class _Run(RunState):
    """The tabular route's run: the product's tables, the method, the Q-learner."""

    def __init__(self, config: TrainConfig) -> None:
        super().__init__(config)
        self.product = tabular_product(config.env, config.spec, config.labeller,
                                       config.distance_function, config.state_key,
                                       config.env_kwargs, config.agent.max_episode_steps)
        check_method(self.product, config.method, config.env)
        _check_spec(self.product, config)
        self.optimal = optimal_steps(self.product)
        kind = get_method(config.method)
        self.method: Method = kind(self.product, config.settings, gamma=config.agent.gamma,
                                   seed=config.seed)
        if self.method.round_steps is not None:  # rounds end on whole batches
            b = config.agent.n_envs
            self.method.round_steps = max(b, -(-self.method.round_steps // b) * b)
        self.first_data, self.first_batch = self.method.min_budget(), config.agent.n_envs
        agent = config.agent
        if kind.counterfactual and not agent.counterfactual:
            agent = replace(agent, counterfactual=True)
        self.q_config = agent
        self.learner: QLearner | None = None
        self.q_seconds = 0.0

    @property
    def agent_steps(self) -> int:
        return self.learner.env_steps if self.learner else 0

    @property
    def data_steps(self) -> int:
        return self.method.env_steps

    @property
    def rounds(self) -> int:
        return int(getattr(self.method, "rounds", 0))

    def start(self) -> None:
        table = self.method.start(self.rng)
        self.learner = QLearner(self.product, self.q_config, table)
        self.learner.q[:] = self.method.q_init

    def round_end(self) -> int | None:
        return self.method.round_end(self.agent_steps)

    def finished(self) -> bool:
        return self.method.finished(self.evals)

    def update(self) -> None:
        assert self.learner is not None
        table = self.method.update(self.learner, self.rng)
        if table is not None:
            self.learner.set_table(table)

    def train_chunk(self, chunk: int) -> EpisodeBatch:
        learner = self.learner
        assert learner is not None
        t1 = time.perf_counter()
        batch = learner.run(chunk, self.rng, self.method.observer)
        self.q_seconds += time.perf_counter() - t1
        if not np.isfinite(learner.q).all():
            a = self.config.agent
            raise RlafError(f"Q-learning diverged (non-finite Q values) at {self.env_steps} "
                            f"env steps; lower --lr (now {a.lr}) or --gamma (now {a.gamma})")
        return batch

    def _greedy(self, n: int, rng: np.random.Generator) -> EvalResult:
        assert self.learner is not None and self.learner.max_episode_steps is not None
        return evaluate(self.product, self.learner.q, n, self.learner.max_episode_steps, rng)

    def info(self) -> dict[str, Any]:
        assert self.learner is not None
        return {"agent": "tabular", "n_envs": self.config.agent.n_envs,
                "counterfactual": self.learner.config.counterfactual,
                "q_learning_s": round(self.q_seconds, 3),
                "reward_env_steps": self.method.env_steps,
                "reward_model_s": round(self.method.reward_seconds, 3), **self.method.info()}

    # ---- checkpoints
    def _save_agent(self) -> tuple[dict[str, Any], dict[str, np.ndarray],
                                   dict[str, torch.Tensor]]:
        assert self.learner is not None
        m_js, m_arrays, m_tensors = self.method.state()
        arrays = {f"learner.{k}": v for k, v in self.learner.arrays().items()}
        arrays["table.reward"] = self.learner.table.reward
        arrays["table.terminal_value"] = self.learner.table.terminal_value
        arrays.update({f"method.{k}": v for k, v in m_arrays.items()})
        return {"q_seconds": self.q_seconds, "method": m_js}, arrays, m_tensors

    def _load_agent(self, ck: Checkpoint) -> None:
        a, s = ck.arrays, ck.state
        self.method.load_state(s["method"], {k[7:]: v for k, v in a.items()
                                             if k.startswith("method.")}, dict(ck.tensors))
        table = self.method.restore_table(RewardTable(a["table.reward"],
                                                      a["table.terminal_value"]))
        self.learner = QLearner(self.product, self.q_config, table)
        self.learner.load_arrays({k[8:]: v for k, v in a.items() if k.startswith("learner.")})
        _check_learner(self.learner)
        self.q_seconds = float(s["q_seconds"])


def make_run(config: TrainConfig) -> RunState:
    """The run of a resolved config, on the route its ``agent_type`` names."""
    if config.agent_type == "tabular":
        return _Run(config)
    # The neural route imports torch; the tabular one never does.
    from rlaf_learn.experiments.neural import NeuralRun

    return NeuralRun(config)


def train(config: TrainConfig, out_dir: str | os.PathLike[str],
          progress: Callable[[Progress], None] | None = None,
          should_stop: Callable[[], bool] | None = None, *,
          overwrite: bool = False) -> dict[str, Any]:
    """Train ``config`` into the run folder ``out_dir``; returns the summary.

    ``progress`` is called after every chunk of agent steps; when
    ``should_stop()`` turns true the run writes a checkpoint and raises
    :class:`TrainingInterrupted` (:func:`resume` continues it). A user's
    mistake raises :class:`~rlaf_spec.errors.RlafError` before any file is written.

    The folder must be new, empty, or hold this same run: an interrupted one
    is resumed, a finished one is left as it is (its summary is returned).
    Anything else (another run, a damaged one, files rlaf did not write) is
    refused unless ``overwrite``, which deletes rlaf's own run files and never
    anything else. A lock keeps a second run (``train`` or ``resume``) out of
    the folder while this one runs.
    """
    t0 = time.perf_counter()
    config = resolve(config)
    run = make_run(config)
    run.check_budget()  # a resumed run is past its reward data: resume() does not check
    out = Path(out_dir)
    if out.is_dir():  # refuse a foreign folder before putting a lock file into it
        refuse_foreign(out, overwrite)
    make_folder(out)
    with lock_folder(out):
        if claim(out, config, overwrite):
            return _continue(run, out, progress, should_stop, t0, rerun=True)
        write_json(out / CONFIG_FILE, config.to_json())
        return _first(run, out, progress, should_stop, t0)


def _first(run: RunState, out: Path, progress: Callable[[Progress], None] | None,
           should_stop: Callable[[], bool] | None, t0: float) -> dict[str, Any]:
    """Start ``run`` from nothing, its config.json already written."""
    try:
        run.start()
        run.wall += time.perf_counter() - t0
        return _loop(run, out, progress, should_stop)
    except TrainingInterrupted:
        raise
    except BaseException:
        # A run that fails before its first checkpoint leaves nothing to resume; without
        # its config.json the folder is free again for the corrected command.
        if not has_checkpoint(out):
            (out / CONFIG_FILE).unlink(missing_ok=True)
        raise


def _continue(run: RunState, out: Path, progress: Callable[[Progress], None] | None,
              should_stop: Callable[[], bool] | None, t0: float,
              rerun: bool = False) -> dict[str, Any]:
    """Continue ``run`` from the checkpoint in ``out`` (from the start when it has none).

    ``rerun``: called by :func:`train` for a folder holding this run, which it says.
    """
    summary = read_summary(out) if (out / SUMMARY_FILE).exists() else None
    if summary is not None:  # finished: the checkpoint says the same
        if rerun:
            log.warning("%s already holds this run, finished; nothing to do (pass "
                        "--overwrite to train it again)", out)
        return summary
    if not has_checkpoint(out):  # stopped before its first checkpoint: nothing was kept
        return _first(run, out, progress, should_stop, t0)
    ck = load_checkpoint(out)
    try:
        run.load(ck)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise damaged(out / CHECKPOINT_DIR, f"{type(exc).__name__}: {exc}", out) from None
    run.wall += time.perf_counter() - t0
    if rerun and not run.done:
        log.warning("%s holds an interrupted run of this configuration: resuming it at %d "
                    "env steps (pass --overwrite to start over instead)", out, run.env_steps)
    return _loop(run, out, progress, should_stop)


def resume(out_dir: str | os.PathLike[str], progress: Callable[[Progress], None] | None = None,
           should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Continue the run in ``out_dir`` from its checkpoint; equal to never stopping.

    A finished run is left as it is (its summary is returned); a damaged one
    raises an error naming the file and saying how to start over.
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    if not (out / CONFIG_FILE).is_file():
        what = "holds no rlaf run (no config.json)" if out.is_dir() else "is not a folder"
        raise RlafError(f"{out} {what}; --resume takes the --out folder of an earlier "
                        "`rlaf train`")
    with lock_folder(out):
        config = read_run_config(out, "the run cannot be resumed; start it over with the "
                                      "original `rlaf train` command and --overwrite")
        run = make_run(config)
        refuse_foreign(out, overwrite=True)  # only those in the checkpoint stop a resume
        sweep(out)
        return _continue(run, out, progress, should_stop, t0)


def _loop(run: RunState, out: Path, progress: Callable[[Progress], None] | None,
          should_stop: Callable[[], bool] | None) -> dict[str, Any]:
    c = run.config
    assert c.steps is not None
    last_save = time.perf_counter()
    t_mark = time.perf_counter()
    while not run.done:
        agent_steps = run.agent_steps
        budget_left = c.steps - run.env_steps
        round_end = run.round_end()
        round_left = round_end - agent_steps if round_end is not None else None
        # The evaluation points are the same for every method, in env steps of any kind
        # (DESIGN 5.2); a method's own data collection may jump over some of them.
        point = c.evaluation.next_point(run.env_steps)
        chunk = min(point - run.env_steps, budget_left,
                    round_left if round_left is not None else budget_left)
        if chunk <= 0 or run.finished():
            run.done = True
            break
        batch = run.train_chunk(chunk)
        run.log.extend(batch, run.data_steps)
        now = time.perf_counter()
        run.wall += now - t_mark
        t_mark = now
        at_round = round_end is not None and run.agent_steps >= round_end
        if run.env_steps >= point or at_round or run.env_steps >= c.steps:
            run.evaluate(round_end=at_round)
        if at_round and run.env_steps < c.steps and not run.finished():
            run.update()
            now = time.perf_counter()
            run.wall += now - t_mark
            t_mark = now
        if progress is not None:
            ts, tl = run.log.recent()
            ev = run.evals[-1] if run.evals else {}
            progress(Progress(run.env_steps, c.steps, len(run.log), ts, tl,
                              ev.get("success_rate", math.nan), ev.get("mean_length", math.nan),
                              run.rounds))
        if should_stop is not None and should_stop():
            run.save(out)
            run.log.write_csv(out / METRICS_FILE)
            raise TrainingInterrupted(out, run.env_steps)
        if now - last_save > c.checkpoint_seconds:
            run.save(out)
            run.log.write_csv(out / METRICS_FILE)
            last_save = time.perf_counter()
    return _finish(run, out, t_mark)


def _finish(run: RunState, out: Path, t_mark: float) -> dict[str, Any]:
    c = run.config
    ev = run.final_evaluation()
    run.wall += time.perf_counter() - t_mark
    solved = next((e for e in run.evals
                   if solved_points(np.array([e["success_rate"]]), np.array([e["mean_length"]]),
                                    run.optimal)[0]), None)
    info = run.info()
    summary: dict[str, Any] = {
        "env": c.env, "method": c.method, "seed": c.seed, "spec": c.spec,
        "success_rate": ev.success_rate, "mean_length": ev.mean_length,
        "mean_true_return": ev.mean_true_return, "optimal_steps": run.optimal,
        "length_ratio": ev.mean_length / run.optimal if run.optimal else None,
        "env_steps": run.env_steps, "budget": c.steps, "agent_env_steps": run.agent_steps,
        "reward_env_steps": info.pop("reward_env_steps"), "episodes": len(run.log),
        "wall_s": round(run.wall, 3), "eval_s": round(run.eval_seconds, 3),
        "solved_env_steps": solved["env_steps"] if solved else None,
        "solved_wall_s": solved["wall_s"] if solved else None,
        "steps_per_s": round(run.env_steps / run.wall) if run.wall > 0 else None,
        **info,
    }
    summary = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
               for k, v in summary.items()}
    run.done = True
    run.save(out)
    run.log.write_csv(out / METRICS_FILE)
    _write_evals(run.evals, out / EVAL_FILE)
    try:
        a = run.log.arrays()
        curve = {k: np.array([e[k] for e in run.evals], dtype=float)
                 for k in ("env_steps", "success_rate", "mean_length")}
        plot_learning_curve(a["env_steps"], a["success"].astype(float), a["length"].astype(float),
                            curve["env_steps"], curve["success_rate"], curve["mean_length"],
                            run.optimal, f"{c.method} on {c.env} (seed {c.seed})",
                            out / CURVE_FILE)
    except Exception as exc:  # a plot must never lose a finished run
        log.warning("could not draw the learning curve: %s", exc)
    write_json(out / SUMMARY_FILE, summary)  # last: its presence means "finished"
    return summary


EVAL_COLUMNS = ("env_steps", "wall_s", "success_rate", "mean_length", "mean_true_return",
                "round_end")


def _write_evals(evals: list[dict[str, float]], path: Path) -> None:
    write_csv(path, EVAL_COLUMNS, ([str(e[k]) if k in ("env_steps", "round_end")
                                    else f"{e[k]:.4f}" for k in EVAL_COLUMNS] for e in evals))
