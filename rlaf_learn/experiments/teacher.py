"""The teacher of a transfer: a finished ``rlaf train`` run folder, read back or trained.

Shared by ``rlaf transfer`` (:mod:`rlaf_learn.experiments.transfer`) and
``rlaf validate-scoring`` (:mod:`rlaf_learn.experiments.validate_scoring`):
:func:`train_teacher` trains one into a run folder with :func:`rlaf_learn.train`,
:func:`load_teacher` reads the Q-table of a finished one from its checkpoint,
and :func:`distil_teacher` turns it into the transition-value table of
:mod:`rlaf_learn.feedback.transition_values` (:func:`distil_run` writes it into
the run folder, as a comparison's teacher jobs do). :func:`teacher_config` is
the default teacher of a student run: its env's small grid
(:func:`teacher_env`), trained by :data:`DEFAULT_TEACHER_METHOD`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rlaf_learn.envs.registry import ENVS, entry
from rlaf_learn.experiments.checkpoint import Checkpoint, load_checkpoint
from rlaf_learn.experiments.config import TrainConfig, resolve
from rlaf_learn.experiments.run_folder import CONFIG_FILE, SUMMARY_FILE, read_config
from rlaf_learn.experiments.train import Progress, make_run, train
from rlaf_learn.feedback.transition_values import TransitionValues, distil, teacher_experience
from rlaf_learn.settings import require_fields
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec.errors import RlafError

__all__ = ["DEFAULT_TEACHER_METHOD", "TABLE_FILE", "DistilSettings", "Teacher", "distil_run",
           "distil_teacher", "load_teacher", "teacher_config", "teacher_env", "train_teacher"]

#: The file of a distilled table in a transfer folder or a comparison's teacher run.
TABLE_FILE = "transition_values.json"

#: How a teacher is trained unless told otherwise. An RLAF teacher, because its learned
#: reward is anchored with its maximum at acceptance, so its Q-values rise towards the goal
#: and its transition values rank progress (docs/transfer.md, "Which teacher": a ``crm``
#: teacher's fall, r = -0.73 with the true return); ``static``, because its reward is
#: learned once from coverage data, so its values are those of a fixed reward, in the units
#: the ``-plan`` target uses, and it solves every small grid on every seed.
DEFAULT_TEACHER_METHOD = "static"


@dataclass(frozen=True)
class DistilSettings:
    """How the teacher's experience is drawn for distillation (see transition_values)."""

    experience_rollouts: int = 1000
    """Teacher rollouts from the start state whose steps are averaged into Q_dfa."""
    experience_levels: int = 20
    """Groups of rollouts, epsilon evenly spaced over the teacher's training range."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "experience_rollouts": (1 <= self.experience_rollouts <= 10**7,
                                    "must be in [1, 10**7]"),
            "experience_levels": (1 <= self.experience_levels <= 10_000,
                                  "must be in [1, 10000]"),
        })


@dataclass(frozen=True, eq=False)
class Teacher:
    """A trained teacher on a grid: its run's config, product and final Q-table ``(S*Q, A)``
    (a DQN teacher's Q-network read out at every product state)."""

    config: TrainConfig
    product: TabularProduct
    q: np.ndarray
    run_dir: Path


def teacher_env(student_env: str) -> str:
    """The small grid whose teacher a student env learns from: the same task on the grid
    the student's layout enlarges.

    >>> teacher_env("rlaf/IronSwordStudent-v0")
    'rlaf/IronSword-v0'
    """
    e = entry(student_env)
    layout = str(e.kwargs.get("layout", ""))
    if layout.endswith("_student"):
        small = layout.removesuffix("_student")
        for t in ENVS.values():
            if t.entry_point == e.entry_point and t.kwargs.get("layout") == small:
                return t.id
    students = ", ".join(i for i, x in ENVS.items()
                         if str(x.kwargs.get("layout", "")).endswith("_student"))
    raise RlafError(f"{student_env} is not a student env, so it has no teacher env; the "
                    f"transfer methods train on the students: {students}")


def teacher_config(student: TrainConfig, method: str | None = None, steps: int | None = None,
                   env: str | None = None) -> TrainConfig:
    """The teacher of the student run ``student``: on ``env`` (default: :func:`teacher_env`
    of the student's), with its spec and seed, ``method`` (default
    :data:`DEFAULT_TEACHER_METHOD`) at its default settings, ``steps`` env steps (default:
    the teacher env's budget)."""
    env = env or teacher_env(student.env)
    try:
        return TrainConfig(env=env, method=method or DEFAULT_TEACHER_METHOD, spec=student.spec,
                           seed=student.seed, steps=steps)
    except RlafError as exc:
        raise RlafError(f"the teacher (--teacher-method): {exc}") from None


def load_teacher(run_dir: str | os.PathLike[str]) -> Teacher:
    """The teacher of the finished run in ``run_dir`` (an ``rlaf train --out`` folder)."""
    out = Path(run_dir)
    fix = "give --teacher-run the --out folder of a finished `rlaf train`"
    if not (out / CONFIG_FILE).is_file():
        what = "holds no rlaf run (no config.json)" if out.is_dir() else "is not a folder"
        raise RlafError(f"teacher run {out} {what}; {fix}")
    if not (out / SUMMARY_FILE).is_file():
        raise RlafError(f"teacher run {out} has not finished (no summary.json); finish it with "
                        f"`rlaf train --resume {out}`, or {fix}")
    config = read_config(out, fix)
    if config.agent_type == "td3":
        raise RlafError(f"teacher run {out} is a TD3 run: its actions are continuous and the "
                        f"students are grids; {fix} on a grid (tabular or --agent dqn)")
    product = TabularProduct.from_env(config.env, config.spec)
    ck = load_checkpoint(out)
    q = (_network_q_table(config, product, ck) if config.agent_type == "dqn"
         else ck.arrays.get("learner.q"))
    want = (product.n_env_states * product.n_dfa_states, product.n_actions)
    if q is None or q.shape != want or not np.isfinite(q).all():
        raise RlafError(f"teacher run {out}: its checkpoint holds no finite Q-table of shape "
                        f"{want}; {fix}")
    return Teacher(config, product, np.asarray(q, dtype=np.float64), out)


def _network_q_table(config: TrainConfig, product: TabularProduct, ck: Checkpoint
                     ) -> np.ndarray:
    """A DQN teacher's Q-network read out at every product state of its grid, as the
    ``(S*Q, A)`` table a tabular teacher has (the grid's observation is its state)."""
    run = make_run(config)
    run.load(ck)
    agent = getattr(run, "agent", None)
    if agent is None or not hasattr(agent, "q_values"):
        raise ValueError(f"a {config.agent_type} run has no Q-network")
    n_s, n_q = product.n_env_states, product.n_dfa_states
    s = np.repeat(np.arange(n_s, dtype=np.int64), n_q)
    q = np.tile(np.arange(n_q, dtype=np.int64), n_s)
    return np.asarray(agent.q_values({"": s}, q), dtype=np.float64)


def train_teacher(config: TrainConfig, out: str | os.PathLike[str],
                  progress: Callable[[Progress], None] | None = None,
                  should_stop: Callable[[], bool] | None = None) -> Teacher:
    """Train (or resume, or find finished) the teacher run ``config`` in ``out``."""
    done = Path(out) / SUMMARY_FILE
    if not (done.is_file() and read_config(Path(out), "") == resolve(config)):
        train(config, out, progress, should_stop)
    return load_teacher(out)


def distil_run(run_dir: str | os.PathLike[str], seed: int,
               settings: DistilSettings | None = None) -> Path:
    """Distil the finished run in ``run_dir`` into ``run_dir/transition_values.json``."""
    path = Path(run_dir) / TABLE_FILE
    distil_teacher(load_teacher(run_dir), settings or DistilSettings(), seed).save(path)
    return path


def distil_teacher(teacher: Teacher, settings: DistilSettings, seed: int) -> TransitionValues:
    """``Q_dfa`` of ``teacher`` from its experience, drawn with the generator of ``seed``."""
    agent = resolve(teacher.config).agent
    rng = np.random.default_rng([seed, 3])
    segments = teacher_experience(teacher.product, teacher.q, rng,
                                  n_rollouts=settings.experience_rollouts,
                                  length=agent.max_episode_steps,
                                  epsilon=(agent.epsilon_end, agent.epsilon_start),
                                  levels=settings.experience_levels)
    source: dict[str, Any] = {
        "env": teacher.config.env, "spec": teacher.config.spec,
        "method": teacher.config.method, "seed": teacher.config.seed,
        "run": str(teacher.run_dir),
        "experience": {"rollouts": settings.experience_rollouts,
                       "levels": settings.experience_levels,
                       "length": agent.max_episode_steps,
                       "epsilon": [agent.epsilon_end, agent.epsilon_start],
                       "start": "initial state", "seed": seed},
        "q_value": "mean teacher Q(s, q, a) over the steps that fire the edge",
    }
    return distil(teacher.product, teacher.q, segments, source)
