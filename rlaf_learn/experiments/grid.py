"""The job model and the folder layout of a comparison.

A :class:`Job` is one training run of a comparison: a whole
:class:`~rlaf_learn.experiments.train.TrainConfig`. :func:`grid` builds the
jobs of a base config x envs x methods x seeds. A comparison folder ``OUT``
holds, per job, the run folder ``OUT/<env-slug>/<method>/seed<k>/`` (what
:func:`rlaf_learn.train` writes, plus ``job.json``: the job's resolved
config and the code version), ``OUT/failed/<job-slug>.txt`` for a failed
job, ``OUT/grid.json`` (the grid of the last call) and ``OUT/.scratch/``,
where running jobs write before their files are installed.

A job is *finished* when its ``summary.json`` parses; a finished job belongs
to a grid only when its stored config is the job's (:func:`job_key`,
:func:`first_difference`), so a rerun with another budget or other settings
cannot reuse old results silently.

A transfer method's job (a student) carries its teacher's config
(:func:`~rlaf_learn.experiments.teacher.teacher_config`). The comparison
trains each teacher once, as a *teacher job* (``distil``: the run's transition
values are distilled into its folder), in ``OUT/teachers/<env-slug>/<method>/seed<k>/``,
and every student of that teacher env, method and seed uses its table. The
teacher is part of the student's key; where its table lies is not.

>>> from rlaf_learn.experiments.config import TrainConfig
>>> jobs = grid(TrainConfig("rlaf/IronSword-v0", steps=100), methods=["known", "crm"], seeds=2)
>>> [j.key for j in jobs]
['rlaf_IronSword-v0/known/seed0', 'rlaf_IronSword-v0/known/seed1', \
'rlaf_IronSword-v0/crm/seed0', 'rlaf_IronSword-v0/crm/seed1']
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rlaf_learn.experiments.config import TrainConfig, resolve
from rlaf_learn.experiments.run_files import read_json
from rlaf_learn.experiments.teacher import teacher_config
from rlaf_learn.methods import get_method
from rlaf_spec.errors import RlafError

__all__ = [
    "FAILED_DIR", "GRID_FILE", "JOB_FILE", "SCRATCH_DIR", "SUMMARY_FILE", "TEACHERS_DIR", "Job",
    "config_key", "env_slug", "failure_file", "finished_folders", "first_difference", "grid",
    "is_finished", "job_dir", "job_key", "resolved_json", "stored_config", "teacher_job",
]

JOB_FILE = "job.json"
SUMMARY_FILE = "summary.json"
GRID_FILE = "grid.json"
FAILED_DIR = "failed"
#: Where running jobs write; whatever a killed job leaves here is removed by the next run.
SCRATCH_DIR = ".scratch"
#: Where a comparison keeps its teachers' runs (a comparison folder of its own).
TEACHERS_DIR = "teachers"

#: Settings of a TrainConfig that do not change what a run computes: not part of its key.
NOT_KEYED = ("checkpoint_seconds",)


def env_slug(env_id: str) -> str:
    """Folder name of an env id: the namespace separator becomes ``_``.

    >>> env_slug("rlaf/IronSword-v0")
    'rlaf_IronSword-v0'
    """
    return env_id.replace("/", "_")


@dataclass(frozen=True)
class Job:
    """One training run of a comparison: its whole config."""

    config: TrainConfig
    teacher: TrainConfig | None = None
    """A student's teacher: the run whose distilled transition values its method uses."""
    distil: bool = False
    """A teacher job: after training, distil the run's transition values into its folder."""

    @property
    def env(self) -> str:
        return self.config.env

    @property
    def method(self) -> str:
        return self.config.method

    @property
    def seed(self) -> int:
        return self.config.seed

    @property
    def key(self) -> str:
        """``<env-slug>/<method>/seed<k>``: the job's folder below the comparison folder."""
        return f"{env_slug(self.env)}/{self.method}/seed{self.seed}"

    @property
    def slug(self) -> str:
        """The key as one file name: ``<env-slug>__<method>__seed<k>``."""
        return self.key.replace("/", "__")

    def to_json(self) -> dict[str, Any]:
        """The job as a JSON object: ``{"config": config.to_json()}``, with ``"teacher"``
        (its config) for a student and ``"distil": true`` for a teacher job."""
        data: dict[str, Any] = {"config": self.config.to_json()}
        if self.teacher is not None:
            data["teacher"] = self.teacher.to_json()
        if self.distil:
            data["distil"] = True
        return data

    @classmethod
    def from_json(cls, data: Any, where: str = "job") -> Job:
        """Inverse of :meth:`to_json` (other keys, such as ``code``, are ignored)."""
        if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
            raise RlafError(f"{where}: expected a JSON object with a \"config\" object")
        teacher = data.get("teacher")
        if teacher is not None and not isinstance(teacher, dict):
            raise RlafError(f"{where}.teacher: expected a JSON object, got {teacher!r}")
        return cls(TrainConfig.from_json(data["config"], f"{where}.config"),
                   None if teacher is None else
                   TrainConfig.from_json(teacher, f"{where}.teacher"),
                   data.get("distil") is True)


def teacher_job(job: Job) -> Job:
    """The teacher job of the student ``job``: its teacher's run, distilled."""
    if job.teacher is None:
        raise ValueError(f"{job.key} has no teacher")
    return Job(job.teacher, distil=True)


def grid(base: TrainConfig, envs: Sequence[str] | None = None,
         methods: Sequence[str] | None = None, seeds: int | Sequence[int] | None = None,
         settings: Mapping[str, Any] | None = None, *, teacher_method: str | None = None,
         teacher_steps: int | None = None) -> list[Job]:
    """Every (env, method, seed) job of ``base``, env-major, then method, then seed.

    ``envs``, ``methods`` and ``seeds`` default to the base's own; an int
    ``seeds`` means seeds ``0..K-1``. A method's settings come from
    ``settings[method]`` when given, else from ``base`` when it is that
    method's, else they are the method's defaults. Everything else (budget,
    agent, evaluation, spec) is the base's, the same for every job. A
    transfer method's job without a ``transition_values`` table of its own
    gets a teacher: :func:`~rlaf_learn.experiments.teacher.teacher_config`
    with ``teacher_method`` and ``teacher_steps``. Every config is checked
    here (:func:`~rlaf_learn.experiments.train.resolve`), so a grid that
    cannot run fails before any job has run.
    """
    env_list = [base.env] if envs is None else list(envs)
    method_list = [base.method] if methods is None else list(methods)
    seed_list = ([base.seed] if seeds is None else
                 list(range(seeds)) if isinstance(seeds, int) else list(seeds))
    if not env_list or not method_list or not seed_list:
        raise RlafError("a comparison needs at least one env, one method and one seed")
    for m in settings or {}:
        if m not in method_list:
            raise RlafError(f"settings are given for {m!r}, which is not a method of the grid "
                            f"({', '.join(method_list)})")
    jobs = []
    for e in env_list:
        for m in method_list:
            get_method(m)  # an unknown name raises, listing the known ones
            own = (settings or {}).get(m, base.settings if base.method == m else None)
            row = [Job(replace(base, env=e, method=m, seed=s, settings=own)) for s in seed_list]
            resolve(row[0].config)  # a continuous env or a bad setting fails before any job
            if _needs_teacher(row[0].config):
                row = [replace(j, teacher=teacher_config(j.config, teacher_method,
                                                         teacher_steps)) for j in row]
                assert row[0].teacher is not None
                resolve(row[0].teacher)
            jobs += row
    if len({j.key for j in jobs}) != len(jobs):
        raise RlafError("the grid lists a job twice (same env, method and seed)")
    return jobs


def _needs_teacher(config: TrainConfig) -> bool:
    return bool(getattr(get_method(config.method), "transfer", False)) and \
        config.method_settings.transition_values is None


def job_dir(out: str | os.PathLike[str], job: Job) -> Path:
    """Where ``job``'s files live in the comparison folder ``out``."""
    return Path(out) / job.key


def failure_file(out: str | os.PathLike[str], job: Job) -> Path:
    """Where the error and log of ``job`` go when it fails."""
    return Path(out) / FAILED_DIR / f"{job.slug}.txt"


def is_finished(path: str | os.PathLike[str]) -> bool:
    """Whether the run folder ``path`` holds a ``summary.json`` that parses."""
    try:
        with open(Path(path) / SUMMARY_FILE, encoding="utf-8") as f:
            json.load(f)
    except (OSError, ValueError):
        return False
    return True


def resolved_json(config: TrainConfig) -> dict[str, Any]:
    """The whole config with every default filled in, as JSON (what ``job.json`` stores)."""
    return dict(json.loads(json.dumps(resolve(config).to_json())))


def config_key(config: TrainConfig) -> dict[str, Any]:
    """What identifies a job's results: its resolved config as JSON, minus :data:`NOT_KEYED`.

    Resolving makes a default and the same value given explicitly one key.
    """
    data = resolved_json(config)
    for k in NOT_KEYED:
        data.pop(k, None)
    return data


def _with_teacher(key: dict[str, Any], teacher: dict[str, Any] | None) -> dict[str, Any]:
    """A student's key: its teacher's instead of where the teacher's table lies."""
    if teacher is None:
        return key
    settings = key.get("settings")
    if isinstance(settings, dict):
        key["settings"] = {k: v for k, v in settings.items() if k != "transition_values"}
    return {**key, "teacher": {k: v for k, v in teacher.items() if k not in NOT_KEYED}}


def job_key(job: Job) -> dict[str, Any]:
    """What identifies a job's results: :func:`config_key` of its config, and for a student
    that of its teacher (the table's path left out: the teacher says what is in it)."""
    return _with_teacher(config_key(job.config),
                         None if job.teacher is None else config_key(job.teacher))


def stored_config(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The key of the run in folder ``path`` (as :func:`job_key`): its ``job.json`` config
    and teacher, else its ``config.json`` (folders of older versions), minus
    :data:`NOT_KEYED`; ``None`` if neither is readable."""
    path = Path(path)
    data: Any = None
    teacher: Any = None
    for name, pick in ((JOB_FILE, lambda d: d.get("config")), ("config.json", lambda d: d)):
        try:
            raw = read_json(path / name)
        except RlafError:
            continue
        if isinstance(raw, dict) and isinstance(pick(raw), dict):
            data = dict(pick(raw))
            teacher = raw.get("teacher") if name == JOB_FILE else None
            break
    if data is None:
        return None
    for k in NOT_KEYED:
        data.pop(k, None)
    return _with_teacher(data, teacher if isinstance(teacher, dict) else None)


def _flat(data: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    for k, v in data.items():
        if isinstance(v, Mapping):
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


_MISSING = "(not set)"


def first_difference(new: Mapping[str, Any], old: Mapping[str, Any]
                     ) -> tuple[str, Any, Any] | None:
    """``(dotted setting, new value, old value)`` of the first setting that differs, or
    ``None`` when the two configs are the same.

    >>> first_difference({"steps": 10, "agent": {"lr": 0.5}}, {"steps": 10, "agent": {"lr": 1}})
    ('agent.lr', 0.5, 1)
    """
    a, b = dict(_flat(new)), dict(_flat(old))
    for k in [*a, *(k for k in b if k not in a)]:
        if a.get(k, _MISSING) != b.get(k, _MISSING):
            return k, a.get(k, _MISSING), b.get(k, _MISSING)
    return None


def finished_folders(out: str | os.PathLike[str]) -> list[Path]:
    """Every finished run folder of the comparison folder ``out``.

    In the order of the last grid run there (``grid.json``), then any others by folder.
    """
    out = Path(out)
    found = [p.parent for p in sorted(out.glob(f"*/*/seed*/{SUMMARY_FILE}"))
             if is_finished(p.parent)]
    order: dict[str, int] = {}
    try:
        listed = read_json(out / GRID_FILE)
        if isinstance(listed, dict) and isinstance(listed.get("jobs"), list):
            order = {str(k): i for i, k in enumerate(listed["jobs"])}
    except RlafError:
        pass
    found.sort(key=lambda p: order.get(p.relative_to(out).as_posix(), len(order)))
    return found
