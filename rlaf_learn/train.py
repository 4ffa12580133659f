"""The experiment runner of discrete tasks: one loop for every method, a run folder per run.

:func:`train` builds the product MDP of an env and its spec, asks the method
(:mod:`rlaf_learn.methods`) for its reward, runs vectorised Q-learning
(:mod:`rlaf_learn.q_learning`) in chunks, evaluates the greedy policy now and
then, lets the method re-fit its reward between rounds, and writes the run
folder (DESIGN 6):

- ``config.json``: the :class:`TrainConfig`, with every default filled in,
- ``metrics.csv``: one row per finished training episode
  (``env_steps, episode, length, success, true_return``),
- ``eval.csv``: the greedy evaluations (``env_steps, wall_s, success_rate,
  mean_length, mean_true_return, round_end``),
- ``summary.json``: the final greedy evaluation and the run's cost,
- ``learning_curve.png``: success and episode length against env steps,
- ``checkpoint/``: the whole state (:mod:`rlaf_learn.checkpoint`);
  :func:`resume` continues from it and gives what an uninterrupted run gives.

This is the only place that seeds: one ``numpy`` generator from
``config.seed`` for training, one for evaluation, so evaluating more or less
often never changes what the agent learns.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from rlaf_learn.checkpoint import load_checkpoint, restore_rng, rng_state, save_checkpoint
from rlaf_learn.envs.registry import ENVS, entry
from rlaf_learn.methods import EpisodeLog, Method, get_method
from rlaf_learn.product import TabularProduct
from rlaf_learn.q_learning import QConfig, QLearner, RewardTable, evaluate
from rlaf_learn.solve import optimal_steps
from rlaf_spec.errors import RlafError

__all__ = ["ENV_DEFAULTS", "Progress", "TrainConfig", "TrainingInterrupted", "resolve",
           "resume", "train"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a training run; ``None`` means the env's default.

    Equal configs give equal ``metrics.csv`` files. :func:`resolve` fills in
    the defaults (:data:`ENV_DEFAULTS`, then :data:`GENERIC_DEFAULTS`).
    """

    env: str
    """A discrete rlaf environment id, e.g. ``rlaf/DungeonQuest-v0``."""
    method: str = "dynamic"
    """A name of :data:`rlaf_learn.methods.METHODS`."""
    spec: str | None = None
    """A ``.ltl`` file; ``None``: the env's shipped spec."""
    seed: int = 0
    """Seeds everything (training, evaluation, reward model)."""
    steps: int | None = None
    """Budget of env steps, the method's own data collection included."""
    n_envs: int | None = None
    """Parallel copies of the product MDP stepped at once (1 allowed); keep it equal for
    all methods of a comparison (DESIGN 5.1, trap 4)."""
    counterfactual: bool = False
    """Replay each real transition for every DFA state with the method's reward (as
    ``crm`` does); ``crm`` always does."""
    coverage_starts: bool = False
    """Reset finished episodes to a random valid env state and live DFA state instead of
    the start state (the evaluation always starts at the start state)."""
    gamma: float = 0.99
    """Discount of the Q-learner (and of the reward model's segment returns)."""
    lr: float = 0.5
    """Q-learning rate."""
    epsilon_start: float = 1.0
    """Initial exploration rate."""
    epsilon_end: float = 0.05
    """Final exploration rate."""
    epsilon_decay_steps: int | None = None
    """Agent env steps over which epsilon decays linearly."""
    max_episode_steps: int | None = None
    """Episode step limit; ``None``: the env's registered limit."""
    eval_every: int | None = None
    """Agent env steps between greedy evaluations (the learning curve's points)."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation during training (ties broken at random)."""
    final_eval_episodes: int = 100
    """Greedy episodes of the final evaluation in ``summary.json``."""
    n_segments: int | None = None
    """``static``: coverage segments the reward is learned from."""
    segment_length: int = 30
    """``static``: steps per segment."""
    round_segments: int = 300
    """``dynamic``: start-state segments rolled out per round."""
    round_length: int = 60
    """``dynamic``: steps per segment."""
    round_steps: int | None = None
    """``dynamic``: agent env steps of Q-learning between rounds."""
    pairs_per_segment: int = 4
    """``dynamic``: new preference pairs per new segment and round."""
    collect_epsilon: float | None = 0.3
    """``dynamic``: exploration of the rollouts around the greedy policy; ``None``: the
    agent's current epsilon. Rollouts too close to greedy are near-copies whose pairs
    mostly tie, and teach the reward model little."""
    patience: int = 3
    """``dynamic``: stop after this many stable round evaluations."""
    stop_success: float = 0.95
    """``dynamic``: success rate a round evaluation needs to count as stable."""
    reward_lr: float = 0.05
    """Learning rate of the reward model (Adam on the table)."""
    reward_epochs: int = 30
    """Passes over the preference pairs per reward fit."""
    checkpoint_seconds: float = 30.0
    """Wall time between checkpoints (one is also written at the end and on interrupt)."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise RlafError(f"config.json has unknown fields {unknown}; it was written by "
                            "another version of rlaf")
        return cls(**data)


#: Defaults for any env not in :data:`ENV_DEFAULTS`.
GENERIC_DEFAULTS: dict[str, Any] = {
    "steps": 1_500_000, "n_envs": 64, "epsilon_decay_steps": 300_000, "eval_every": 25_600,
    "n_segments": 3000, "round_steps": 51_200,
}

#: Per-env defaults, chosen so that ``static`` and ``dynamic`` solve each env for any
#: seed within about a minute on two cores (docs/results.md has the evidence).
ENV_DEFAULTS: dict[str, dict[str, Any]] = {
    "rlaf/IronSword-v0": {},
    "rlaf/DungeonQuest-v0": {},
    "rlaf/BlindCraftsman-v0": {},
    "rlaf/BuildingBridge-v0": {},
    # 800 env states x 5 DFA states x 3 actions: static needs more segments to cover them.
    "rlaf/MountainCarCollection-v0": {"steps": 2_500_000, "n_segments": 10_000},
    # The larger grids: with 3000 segments static left 2 seeds in 10 looping on two of
    # them, and dynamic needed up to 1.9M env steps (28 rounds) on Blind Craftsman.
    **{f"rlaf/{name}Student-v0": {"steps": 3_000_000, "n_segments": 10_000}
       for name in ("IronSword", "DungeonQuest", "BlindCraftsman", "BuildingBridge")},
}


def resolve(config: TrainConfig) -> TrainConfig:
    """``config`` with every ``None`` replaced by its default, and checked.

    Errors say which setting to change; they do not need the env built.
    """
    e = entry(config.env)  # an unknown id raises, listing the known ones
    if not e.discrete:
        raise RlafError(f"{config.env} is continuous; `rlaf train` trains tabular agents on "
                        "the discrete envs: " + ", ".join(i for i, x in ENVS.items()
                                                          if x.discrete))
    get_method(config.method)
    defaults = {**GENERIC_DEFAULTS, **ENV_DEFAULTS.get(config.env, {}),
                "max_episode_steps": e.max_episode_steps}
    c = replace(config, **{k: v for k, v in defaults.items() if getattr(config, k) is None})
    assert c.n_envs is not None and c.steps is not None and c.eval_every is not None
    checks = [
        (c.n_envs >= 1, f"--envs {c.n_envs}: need at least 1 parallel copy"),
        (c.steps >= 1, f"--steps {c.steps}: the budget must be positive"),
        (0.0 < c.gamma < 1.0, f"gamma={c.gamma} must be in (0, 1)"),
        (0.0 < c.lr <= 1.0, f"--lr {c.lr} must be in (0, 1]"),
        (0.0 <= c.epsilon_end <= c.epsilon_start <= 1.0,
         f"need 0 <= epsilon_end <= epsilon_start <= 1; got {c.epsilon_end}, "
         f"{c.epsilon_start}"),
        (c.eval_episodes >= 1 and c.final_eval_episodes >= 1,
         "eval_episodes and final_eval_episodes must be >= 1"),
        (c.patience >= 1, f"patience={c.patience} must be >= 1"),
    ]
    for ok, message in checks:
        if not ok:
            raise RlafError(message)
    # Chunks of whole batches keep every run's chunking, and so its result, the same.
    b = c.n_envs
    c = replace(c, eval_every=max(b, -(-c.eval_every // b) * b),
                round_steps=max(b, -(-(c.round_steps or 0) // b) * b))
    return c


def _check_spec(product: TabularProduct, config: TrainConfig) -> None:
    """The spec and the env must speak about the same propositions."""
    spec_props, env_props = set(product.dfa.props), set(product.model.props)
    where = config.spec or "the default spec"
    missing = sorted(spec_props - env_props)
    if missing:
        raise RlafError(f"{where} uses {', '.join(missing)}, which {config.env} never labels "
                        f"(it labels {', '.join(sorted(env_props))}); rename the "
                        "propositions in the spec or pick the env the spec was written for")
    extra = sorted(env_props - spec_props)
    if extra:
        log.warning("%s labels %s, which %s does not declare: the task ignores them",
                    config.env, ", ".join(extra), where)
    if optimal_steps(product) is None:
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


class TrainingInterrupted(Exception):
    """Training stopped on request; the checkpoint in :attr:`out_dir` resumes it."""

    def __init__(self, out_dir: Path, env_steps: int) -> None:
        super().__init__(f"interrupted at {env_steps} env steps; checkpoint in {out_dir}")
        self.out_dir, self.env_steps = out_dir, env_steps


class _Run:
    """The mutable state of one run, checkpointable as a whole."""

    def __init__(self, config: TrainConfig) -> None:
        self.config = config
        self.product = TabularProduct.from_env(config.env, config.spec)
        _check_spec(self.product, config)
        self.optimal = optimal_steps(self.product)
        self.method: Method = get_method(config.method)(self.product, config)
        need = self.method.min_budget() + (config.n_envs or 1)
        if config.steps is not None and config.steps < need:
            data = self.method.min_budget()
            why = (f"it spends {data} env steps on reward data before the agent's first batch "
                   f"of {config.n_envs}" if data else
                   f"one batch of the {config.n_envs} parallel copies is {config.n_envs} steps")
            raise RlafError(f"--steps {config.steps} is too small to train and evaluate "
                            f"{config.method}: {why}; use --steps {need} or more")
        assert config.epsilon_decay_steps is not None and config.max_episode_steps is not None
        self.q_config = QConfig(
            gamma=config.gamma, lr=config.lr, epsilon_start=config.epsilon_start,
            epsilon_end=config.epsilon_end, epsilon_decay_steps=config.epsilon_decay_steps,
            n_envs=config.n_envs or 1, max_episode_steps=config.max_episode_steps,
            counterfactual=config.counterfactual or self.method.counterfactual,
            coverage_starts=config.coverage_starts)
        self.rng = np.random.default_rng([config.seed, 0])
        self.eval_rng = np.random.default_rng([config.seed, 1])
        self.log = EpisodeLog()
        self.evals: list[dict[str, float]] = []
        self.learner: QLearner | None = None
        self.wall = 0.0
        self.q_seconds = 0.0
        self.eval_seconds = 0.0
        self.done = False

    @property
    def env_steps(self) -> int:
        return (self.learner.env_steps if self.learner else 0) + self.method.env_steps

    def start(self) -> None:
        table = self.method.start(self.rng)
        self.learner = QLearner(self.product, self.q_config, table)

    def evaluate(self, round_end: bool) -> dict[str, float]:
        assert self.learner is not None and self.config.max_episode_steps is not None
        t0 = time.perf_counter()
        ev = evaluate(self.product, self.learner.q, self.config.eval_episodes,
                      self.config.max_episode_steps, self.eval_rng)
        self.eval_seconds += time.perf_counter() - t0
        row = {"env_steps": self.env_steps, "wall_s": round(self.wall, 3),
               "success_rate": ev.success_rate, "mean_length": ev.mean_length,
               "mean_true_return": ev.mean_true_return, "round_end": int(round_end)}
        self.evals.append(row)
        return row

    # ---- checkpoints
    def save(self, out_dir: Path) -> None:
        assert self.learner is not None
        m_js, m_arrays, m_tensors = self.method.state()
        arrays = {f"learner.{k}": v for k, v in self.learner.arrays().items()}
        arrays.update({f"log.{k}": v for k, v in self.log.arrays().items()})
        arrays["table.reward"] = self.learner.table.reward
        arrays["table.terminal_value"] = self.learner.table.terminal_value
        arrays.update({f"method.{k}": v for k, v in m_arrays.items()})
        state = {"rng": rng_state(self.rng), "eval_rng": rng_state(self.eval_rng),
                 "evals": self.evals, "wall": self.wall, "q_seconds": self.q_seconds,
                 "eval_seconds": self.eval_seconds, "done": self.done, "method": m_js}
        save_checkpoint(out_dir, state, arrays, m_tensors)

    def load(self, out_dir: Path) -> None:
        ck = load_checkpoint(out_dir)
        a, s = ck.arrays, ck.state
        self.method.load_state(s["method"], {k[7:]: v for k, v in a.items()
                                             if k.startswith("method.")}, dict(ck.tensors))
        table = RewardTable(a["table.reward"], a["table.terminal_value"])
        self.learner = QLearner(self.product, self.q_config, table)
        self.learner.load_arrays({k[8:]: v for k, v in a.items() if k.startswith("learner.")})
        self.log = EpisodeLog.from_arrays({k[4:]: v for k, v in a.items()
                                           if k.startswith("log.")})
        self.rng, self.eval_rng = restore_rng(s["rng"]), restore_rng(s["eval_rng"])
        self.evals = list(s["evals"])
        self.wall, self.q_seconds = float(s["wall"]), float(s["q_seconds"])
        self.eval_seconds, self.done = float(s["eval_seconds"]), bool(s["done"])


def train(config: TrainConfig, out_dir: str | os.PathLike[str],
          progress: Callable[[Progress], None] | None = None,
          should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Train ``config`` into the run folder ``out_dir``; returns the summary.

    ``progress`` is called after every chunk of agent steps; when
    ``should_stop()`` turns true the run writes a checkpoint and raises
    :class:`TrainingInterrupted` (:func:`resume` continues it). A user's
    mistake raises :class:`~rlaf_spec.errors.RlafError` before any file is written.
    """
    t0 = time.perf_counter()
    config = resolve(config)
    run = _Run(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config.to_json(), indent=2) + "\n")
    # A folder reused for a new run must not keep pieces of the old one.
    for stale in ("summary.json", "metrics.csv", "eval.csv", "learning_curve.png"):
        (out / stale).unlink(missing_ok=True)
    for stale in ("checkpoint", "checkpoint.old", "checkpoint.tmp"):
        shutil.rmtree(out / stale, ignore_errors=True)
    run.start()
    run.wall += time.perf_counter() - t0
    return _loop(run, out, progress, should_stop)


def resume(out_dir: str | os.PathLike[str], progress: Callable[[Progress], None] | None = None,
           should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Continue the run in ``out_dir`` from its checkpoint; equal to never stopping."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    cfg_path = out / "config.json"
    if not cfg_path.is_file():
        raise RlafError(f"{out} holds no config.json; --resume takes the --out directory of "
                        "an earlier `rlaf train`")
    config = TrainConfig.from_json(json.loads(cfg_path.read_text()))
    run = _Run(config)
    run.load(out)
    run.wall += time.perf_counter() - t0
    if run.done and (out / "summary.json").is_file():
        log.info("%s is already finished", out)
        return dict(json.loads((out / "summary.json").read_text()))
    return _loop(run, out, progress, should_stop)


def _loop(run: _Run, out: Path, progress: Callable[[Progress], None] | None,
          should_stop: Callable[[], bool] | None) -> dict[str, Any]:
    c, learner, method = run.config, run.learner, run.method
    assert learner is not None and c.steps is not None and c.eval_every is not None
    last_save = time.perf_counter()
    t_mark = time.perf_counter()
    while not run.done:
        q_steps = learner.env_steps
        budget_left = c.steps - run.env_steps
        round_left = (method.round_steps - q_steps % method.round_steps
                      if method.round_steps else None)
        chunk = min(c.eval_every - q_steps % c.eval_every, budget_left,
                    round_left if round_left is not None else budget_left)
        if chunk <= 0 or method.finished(run.evals):
            run.done = True
            break
        t1 = time.perf_counter()
        batch = learner.run(chunk, run.rng)
        run.q_seconds += time.perf_counter() - t1
        if not np.isfinite(learner.q).all():
            raise RlafError(f"Q-learning diverged (non-finite Q values) at {run.env_steps} "
                            f"env steps; lower --lr (now {c.lr}) or gamma (now {c.gamma})")
        run.log.extend(batch, method.env_steps)
        now = time.perf_counter()
        run.wall += now - t_mark
        t_mark = now
        at_round = (method.round_steps is not None
                    and learner.env_steps % method.round_steps == 0)
        if learner.env_steps % c.eval_every == 0 or at_round or run.env_steps >= c.steps:
            run.evaluate(round_end=at_round)
        if at_round and run.env_steps < c.steps and not method.finished(run.evals):
            table = method.update(learner, run.rng)
            if table is not None:
                learner.set_table(table)
            now = time.perf_counter()
            run.wall += now - t_mark
            t_mark = now
        if progress is not None:
            ts, tl = run.log.recent()
            ev = run.evals[-1] if run.evals else {}
            progress(Progress(run.env_steps, c.steps, len(run.log), ts, tl,
                              ev.get("success_rate", math.nan), ev.get("mean_length", math.nan),
                              getattr(method, "rounds", 0)))
        if should_stop is not None and should_stop():
            run.save(out)
            run.log.write_csv(out / "metrics.csv")
            raise TrainingInterrupted(out, run.env_steps)
        if now - last_save > c.checkpoint_seconds:
            run.save(out)
            run.log.write_csv(out / "metrics.csv")
            last_save = time.perf_counter()
    return _finish(run, out, t_mark)


def _finish(run: _Run, out: Path, t_mark: float) -> dict[str, Any]:
    c, learner = run.config, run.learner
    assert learner is not None and c.max_episode_steps is not None
    ev = evaluate(run.product, learner.q, c.final_eval_episodes, c.max_episode_steps,
                  np.random.default_rng([c.seed, 2]))
    run.wall += time.perf_counter() - t_mark
    solved = next((e for e in run.evals if e["success_rate"] >= 0.95
                   and run.optimal is not None and e["mean_length"] <= 1.1 * run.optimal), None)
    summary: dict[str, Any] = {
        "env": c.env, "method": c.method, "seed": c.seed, "spec": c.spec,
        "success_rate": ev.success_rate, "mean_length": ev.mean_length,
        "mean_true_return": ev.mean_true_return, "optimal_steps": run.optimal,
        "length_ratio": ev.mean_length / run.optimal if run.optimal else None,
        "env_steps": run.env_steps, "budget": c.steps, "agent_env_steps": learner.env_steps,
        "reward_env_steps": run.method.env_steps, "episodes": len(run.log),
        "wall_s": round(run.wall, 3), "q_learning_s": round(run.q_seconds, 3),
        "reward_model_s": round(run.method.reward_seconds, 3),
        "eval_s": round(run.eval_seconds, 3),
        "solved_env_steps": solved["env_steps"] if solved else None,
        "solved_wall_s": solved["wall_s"] if solved else None,
        "n_envs": c.n_envs, "counterfactual": learner.config.counterfactual,
        "steps_per_s": round(run.env_steps / run.wall) if run.wall > 0 else None,
        **run.method.info(),
    }
    summary = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
               for k, v in summary.items()}
    run.done = True
    run.save(out)
    run.log.write_csv(out / "metrics.csv")
    _write_evals(run.evals, out / "eval.csv")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    try:
        a = run.log.arrays()
        curve = {k: np.array([e[k] for e in run.evals], dtype=float)
                 for k in ("env_steps", "success_rate", "mean_length")}
        _plot(a["env_steps"], a["success"].astype(float), a["length"].astype(float),
              curve["env_steps"], curve["success_rate"], curve["mean_length"], run.optimal,
              f"{c.method} on {c.env} (seed {c.seed})", out / "learning_curve.png")
    except Exception as exc:  # a plot must never lose a finished run
        log.warning("could not draw the learning curve: %s", exc)
    return summary


def _write_evals(evals: list[dict[str, float]], path: Path) -> None:
    cols = ("env_steps", "wall_s", "success_rate", "mean_length", "mean_true_return",
            "round_end")
    lines = [",".join(cols)]
    for e in evals:
        lines.append(",".join(str(e[k]) if k in ("env_steps", "round_end") else f"{e[k]:.4f}"
                              for k in cols))
    path.write_text("\n".join(lines) + "\n")


def plot_learning_curve(run_dir: str | os.PathLike[str], optimal: int | None = None,
                        out: str | os.PathLike[str] | None = None) -> Path:
    """Draw ``learning_curve.png`` of a run folder: success and length against env steps.

    Training episodes (epsilon-greedy, a moving average) and the greedy
    evaluations; the optimal length as a dashed line.
    """
    run_dir = Path(run_dir)
    metrics = np.loadtxt(run_dir / "metrics.csv", delimiter=",", skiprows=1, ndmin=2)
    evals = np.loadtxt(run_dir / "eval.csv", delimiter=",", skiprows=1, ndmin=2)
    summary = json.loads((run_dir / "summary.json").read_text())
    return _plot(metrics[:, 0], metrics[:, 3], metrics[:, 2], evals[:, 0], evals[:, 2],
                 evals[:, 3], optimal, f"{summary['method']} on {summary['env']} "
                 f"(seed {summary['seed']})", Path(out) if out else run_dir /
                 "learning_curve.png")


def _plot(x: np.ndarray, success: np.ndarray, length: np.ndarray, ex: np.ndarray,
          e_success: np.ndarray, e_length: np.ndarray, optimal: int | None, title: str,
          path: Path) -> Path:
    # Figure without pyplot: no GUI backend, and a third of the import time.
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.6))
    ax1, ax2 = fig.subplots(1, 2)
    if x.size:
        k = max(1, min(200, x.size // 20))
        kernel = np.ones(k) / k
        step = max(1, (x.size - k + 1) // 2000)  # a few thousand points draw the same line
        for ax, y in ((ax1, success), (ax2, length)):
            ax.plot(x[k - 1:][::step], np.convolve(y, kernel, "valid")[::step], color="0.6",
                    lw=1, label=f"training episodes (mean of {k})")
    if ex.size:
        ax1.plot(ex, e_success, "o-", ms=3, color="C0", label="greedy evaluation")
        ax2.plot(ex, e_length, "o-", ms=3, color="C0", label="greedy evaluation")
    if optimal:
        ax2.axhline(optimal, ls="--", color="C3", lw=1, label=f"optimal ({optimal})")
    ax1.set(xlabel="env steps", ylabel="success rate", ylim=(-0.05, 1.05))
    ax2.set(xlabel="env steps", ylabel="episode length")
    for ax in (ax1, ax2):
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
