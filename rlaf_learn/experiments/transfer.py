"""One transfer run: teacher, distilled transition values, student (``rlaf transfer``).

:func:`transfer` fills a folder ``DIR``:

- ``DIR/teacher/``: the teacher's run folder (``rlaf train``'s files), trained
  here unless a finished one is given (``teacher_run``);
- ``DIR/transition_values.json``: ``Q_dfa`` distilled from the teacher
  (:mod:`rlaf_learn.feedback.transition_values`, drawn as
  :class:`~rlaf_learn.experiments.teacher.DistilSettings` says);
- ``DIR/student/``: the student's run folder, exactly what ``rlaf train``
  writes (config.json with the table's path in the method's settings,
  metrics.csv, eval.csv, summary.json, the learning curve, the checkpoint).

Each step is skipped when its result is already there, so running the same
transfer again resumes it: a finished teacher is read back, the table is
kept, and the student's run folder resumes (or is left finished) as
:func:`rlaf_learn.train` does.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from rlaf_learn.experiments.config import TrainConfig
from rlaf_learn.experiments.run_files import make_folder
from rlaf_learn.experiments.teacher import (
    TABLE_FILE,
    DistilSettings,
    Teacher,
    distil_teacher,
    load_teacher,
    train_teacher,
)
from rlaf_learn.experiments.train import Progress, train
from rlaf_learn.feedback.transition_values import load_transition_values
from rlaf_learn.methods import get_method
from rlaf_learn.methods.transfer import TRANSFER_METHODS
from rlaf_spec.errors import RlafError

__all__ = ["TABLE_FILE", "transfer"]

TEACHER_DIR, STUDENT_DIR = "teacher", "student"


def transfer(student: TrainConfig, out_dir: str | os.PathLike[str], *,
             teacher: TrainConfig | None = None,
             teacher_run: str | os.PathLike[str] | None = None,
             distil: DistilSettings | None = None,
             progress: Callable[[str, Progress], None] | None = None,
             should_stop: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Teacher, table and student into ``out_dir``; returns the student's summary.

    ``student`` is the student's run (a transfer method; its
    ``transition_values`` setting is filled in here). The teacher is the
    finished run ``teacher_run``, or ``teacher`` trained into
    ``out_dir/teacher``. ``progress(stage, p)`` sees both trainings
    (``stage`` is ``"teacher"`` or ``"student"``).
    """
    kind = get_method(student.method)
    if not getattr(kind, "transfer", False):
        raise RlafError(f"--method {student.method} does not use a teacher; a transfer method "
                        f"is one of {', '.join(TRANSFER_METHODS)}")
    if student.settings is not None and student.settings.transition_values is not None:
        raise RlafError("`rlaf transfer` distils the teacher's table itself; drop "
                        "--transition-values (or use `rlaf train` with it)")
    if (teacher is None) == (teacher_run is None):
        raise ValueError("give exactly one of teacher (to train) and teacher_run")
    out = make_folder(out_dir, "transfer folder")

    def stage(name: str) -> Callable[[Progress], None] | None:
        return None if progress is None else (lambda p: progress(name, p))

    if teacher_run is not None:
        t: Teacher = load_teacher(teacher_run)
    else:
        assert teacher is not None
        t = train_teacher(teacher, out / TEACHER_DIR, stage("teacher"), should_stop)
    table = out / TABLE_FILE
    if table.exists():
        kept = load_transition_values(table)
        if Path(str(kept.source.get("run"))).resolve() != t.run_dir.resolve():
            raise RlafError(f"{table} was distilled from another teacher "
                            f"({kept.source.get('run')}, not {t.run_dir}); give another "
                            "--out folder, or delete the table to distil again")
    else:
        distil_teacher(t, distil or DistilSettings(), student.seed).save(table)
    settings = replace(student.method_settings, transition_values=str(table.resolve()))
    config = replace(student, settings=settings)
    summary = train(config, out / STUDENT_DIR, stage("student"), should_stop)
    return {**summary, "teacher_run": str(t.run_dir), "teacher_method": t.config.method,
            "teacher_env": t.config.env, "transition_values": str(table)}

