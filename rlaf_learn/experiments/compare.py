"""Comparisons: a grid of training jobs run into one folder, then the report.

:func:`compare` (exported as ``rlaf_learn.compare``) is what ``rlaf compare``
and the reproduction call. It runs the jobs of a grid
(:func:`rlaf_learn.experiments.grid.grid`) that are not finished in the
folder yet on a backend (:mod:`~rlaf_learn.experiments.backends`), installs
each run's files into its job folder as it ends, and writes the report
(:mod:`~rlaf_learn.experiments.report`).

A grid with transfer methods first trains the teachers its students need
and has not got yet (teacher jobs, :func:`~rlaf_learn.experiments.grid.teacher_job`,
into ``out/teachers/``), then the students, each with its teacher's table;
a student whose teacher failed fails without running.

Installing writes ``summary.json`` last and atomically, so "finished" is
simply "``summary.json`` is there and parses", whatever the backend. A
finished job is reused only when its stored config is the job's; a grid that
differs refuses with the first differing setting, unless ``overwrite``,
which reruns the stale jobs.

From Python (docs/experiments.md has a worked example that a test runs)::

    base = rlaf_learn.TrainConfig("rlaf/IronSword-v0", steps=60_000)
    jobs = rlaf_learn.grid(base, methods=["known", "crm"], seeds=2)
    done = rlaf_learn.compare(jobs, "runs/cmp", workers=2)
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

from rlaf_learn.experiments.backends import (
    BACKENDS,
    Backend,
    ExecuteFn,
    JobOutcome,
    execute,
    run_local,
    run_ray,
    sweep_scratch,
)
from rlaf_learn.experiments.grid import (
    GRID_FILE,
    JOB_FILE,
    SCRATCH_DIR,
    SUMMARY_FILE,
    TEACHERS_DIR,
    Job,
    failure_file,
    first_difference,
    is_finished,
    job_dir,
    job_key,
    resolved_json,
    stored_config,
    teacher_job,
)
from rlaf_learn.experiments.report import write_report
from rlaf_learn.experiments.run_files import (
    lock_folder,
    make_folder,
    write_bytes,
    write_json,
    write_text,
)
from rlaf_learn.experiments.teacher import TABLE_FILE
from rlaf_learn.experiments.version import code_version
from rlaf_spec.errors import RlafError

__all__ = ["CompareResult", "JobResult", "compare", "install", "pending_jobs",
           "run_comparison", "stale_jobs"]

log = logging.getLogger(__name__)

LOG_FILE = "train.log"


def install(out: str | os.PathLike[str], outcome: JobOutcome, code: str | None = None) -> Path:
    """Write a successful outcome's files into its job folder; ``summary.json`` last.

    ``job.json`` records the job's whole resolved config and ``code``
    (:func:`~rlaf_learn.experiments.version.code_version` of the driver). A
    folder already there (an interrupted or a stale run) is replaced. A failed
    outcome goes to ``out/failed/<job-slug>.txt`` (error, then log) instead.
    """
    out = Path(out)
    if not outcome.ok:
        path = failure_file(out, outcome.job)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, f"{outcome.error}\n\n--- log ---\n{outcome.log}")
        return path
    target = job_dir(out, outcome.job)
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    files = dict(outcome.files)
    summary = files.pop(SUMMARY_FILE)
    job = outcome.job
    record = {"config": resolved_json(job.config),
              **({"teacher": resolved_json(job.teacher)} if job.teacher is not None else {}),
              **({"distil": True} if job.distil else {}), "code": code or "unknown"}
    files[JOB_FILE] = json.dumps(record, indent=2).encode()
    files[LOG_FILE] = outcome.log.encode()
    for name, data in files.items():
        p = target / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    write_bytes(target / SUMMARY_FILE, summary)
    failure_file(out, outcome.job).unlink(missing_ok=True)
    return target


def stale_jobs(out: str | os.PathLike[str], jobs: Sequence[Job]
               ) -> list[tuple[Job, tuple[str, object, object]]]:
    """The finished jobs of ``jobs`` in ``out`` whose stored config is not theirs, each
    with its first difference ``(setting, value of the job, value stored)``."""
    stale = []
    for j in jobs:
        folder = job_dir(out, j)
        if not is_finished(folder):
            continue
        stored = stored_config(folder)
        diff = first_difference(job_key(j), stored or {})
        if diff is not None:
            stale.append((j, diff))
    return stale


def pending_jobs(out: str | os.PathLike[str], jobs: Sequence[Job],
                 overwrite: bool = False) -> list[Job]:
    """The jobs of ``jobs`` to run in ``out`` (in order): those not finished there, and with
    ``overwrite`` those whose finished run has another config.

    Without ``overwrite`` a stale job raises :class:`~rlaf_spec.errors.RlafError` naming the
    first setting that differs.
    """
    stale = stale_jobs(out, jobs)
    if stale and not overwrite:
        job, (setting, new, old) = stale[0]
        more = f" (and {len(stale) - 1} more jobs)" if len(stale) > 1 else ""
        raise RlafError(f"{job_dir(out, job)} holds a finished run of another configuration"
                        f"{more}: {setting} is {old!r} there, {new!r} in this grid; use another "
                        "--out, or --overwrite to rerun the stale jobs")
    rerun = {j.key for j, _ in stale}
    return [j for j in jobs if j.key in rerun or not is_finished(job_dir(out, j))]


@dataclass(frozen=True)
class JobResult:
    """How one job of a comparison went."""

    job: Job
    status: Literal["done", "skipped", "failed"]
    error: str = ""
    """The first line of the error of a failed job."""
    wall_s: float = 0.0


def run_comparison(jobs: Sequence[Job], out: str | os.PathLike[str],
                   backend: Backend = "local", workers: int | None = None,
                   address: str | None = None,
                   on_result: Callable[[JobResult], None] | None = None,
                   execute_fn: ExecuteFn = execute, *,
                   overwrite: bool = False) -> list[JobResult]:
    """Run every job of ``jobs`` not yet finished in ``out``; return one result per job.

    Finished jobs come back as ``skipped`` (and are reported to ``on_result``
    first, before any job runs); the others as ``done`` or ``failed``, in the
    order they end. ``out/grid.json`` records the grid. Nothing runs when a
    finished job has another config and ``overwrite`` is false (see
    :func:`pending_jobs`), nor while another comparison holds the folder's lock.
    """
    if backend not in BACKENDS:
        raise RlafError(f"unknown backend {backend!r}; use one of: {', '.join(BACKENDS)}")
    if backend == "local" and address is not None:
        raise RlafError("--address is for the Ray backend; add --backend ray")
    if len({j.key for j in jobs}) != len(jobs):
        raise RlafError("the grid lists a job twice (same env, method and seed)")
    out = make_folder(out, "comparison folder")
    with lock_folder(out):  # two drivers must never run jobs into one folder
        return _run(jobs, out, backend, workers, address, on_result, execute_fn, overwrite)


def _run(jobs: Sequence[Job], out: Path, backend: Backend, workers: int | None,
         address: str | None, on_result: Callable[[JobResult], None] | None,
         execute_fn: ExecuteFn, overwrite: bool) -> list[JobResult]:
    todo = pending_jobs(out, jobs, overwrite)
    teachers = list({teacher_job(j).key: teacher_job(j) for j in todo if j.teacher}.values())
    teacher_todo = pending_jobs(out / TEACHERS_DIR, teachers, overwrite)
    for root, js in ((out, todo), (out / TEACHERS_DIR, teacher_todo)):
        for j in js:  # a stale run that is rerun must not outlive a failed rerun
            if is_finished(job_dir(root, j)):
                shutil.rmtree(job_dir(root, j))
    write_json(out / GRID_FILE, {"jobs": [j.key for j in jobs]})
    waiting = {j.key for j in todo}
    results = [JobResult(j, "skipped") for j in jobs if j.key not in waiting]
    for r in results:
        if on_result:
            on_result(r)
    if not todo:
        return results
    code = code_version()

    def run(js: list[Job], root: Path) -> Iterator[JobResult]:
        outcomes: Iterator[JobOutcome] = (run_ray(js, address, workers, execute_fn)
                                          if backend == "ray" else
                                          run_local(js, workers, execute_fn, out / SCRATCH_DIR))
        try:
            for outcome in outcomes:
                install(root, outcome, code)
                r = JobResult(outcome.job, "done" if outcome.ok else "failed",
                              outcome.error.strip().splitlines()[0] if outcome.error else "",
                              outcome.wall_s)
                if r.status == "failed":
                    log.info("job %s failed: %s", r.job.key, r.error)
                if on_result:
                    on_result(r)
                yield r
        finally:
            close = getattr(outcomes, "close", None)
            if close:
                close()

    sweep_scratch(out / SCRATCH_DIR)
    try:
        # Teacher jobs report to on_result too (their job's ``distil`` says which they are),
        # but are not among the results: they are not jobs of the grid.
        failed = {r.job.key: r.error for r in run(teacher_todo, out / TEACHERS_DIR)
                  if r.status == "failed"}
        students = []
        for j in todo:
            if j.teacher is None:
                students.append(j)
                continue
            t = teacher_job(j)
            if t.key in failed:
                error = f"its teacher {TEACHERS_DIR}/{t.key} failed: {failed[t.key]}"
                install(out, JobOutcome(j, False, error=error), code)
                results.append(JobResult(j, "failed", error))
                if on_result:
                    on_result(results[-1])
                continue
            table = (job_dir(out / TEACHERS_DIR, t) / TABLE_FILE).resolve()
            settings = replace(j.config.method_settings, transition_values=str(table))
            students.append(replace(j, config=replace(j.config, settings=settings)))
        results += run(students, out)
    finally:
        scratch = out / SCRATCH_DIR
        sweep_scratch(scratch)
        if scratch.is_dir() and not any(scratch.iterdir()):
            scratch.rmdir()
    return results


@dataclass(frozen=True)
class CompareResult:
    """What :func:`compare` did: one result per job, and the report it wrote."""

    results: tuple[JobResult, ...]
    report: Path | None
    """``out/report.md``; ``None`` when no job has finished."""

    def count(self, status: str) -> int:
        """How many jobs ended with ``status`` (``done``, ``skipped`` or ``failed``)."""
        return sum(r.status == status for r in self.results)


def compare(jobs: Sequence[Job], out: str | os.PathLike[str], *,
            backend: Backend = "local", workers: int | None = None,
            address: str | None = None, overwrite: bool = False, plots: bool = True,
            title: str = "Comparison",
            on_result: Callable[[JobResult], None] | None = None,
            execute_fn: ExecuteFn = execute) -> CompareResult:
    """Run the comparison ``jobs`` into the folder ``out``, then write its report.

    Resumes: finished jobs of the same config are kept. The report
    (``summary.csv``, ``report.md``, with ``plots`` the figures) covers the
    grid's finished jobs and lists the failed ones. A script that calls this
    with the local backend must guard its entry point with
    ``if __name__ == "__main__":``, as for any multiprocessing code.
    """
    results = run_comparison(jobs, out, backend, workers, address, on_result, execute_fn,
                             overwrite=overwrite)
    finished = [j for j in jobs if is_finished(job_dir(out, j))]
    report = write_report(out, finished, plots=plots, title=title) if finished else None
    return CompareResult(tuple(results), report)
