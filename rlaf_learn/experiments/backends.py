"""Where the jobs of a comparison run: a local pool of fresh processes, or Ray tasks.

A job runs :func:`execute`: :func:`rlaf_learn.experiments.train.train` in
the worker's own process (a teacher job then distils its transition values,
:func:`~rlaf_learn.experiments.teacher.distil_run`), into a scratch folder whose files come back as
bytes in a :class:`JobOutcome`, so a Ray worker on another machine needs no
shared filesystem. :mod:`~rlaf_learn.experiments.compare` installs them.

Backends:

- ``local`` (:func:`run_local`): at most ``workers`` processes (default: all
  cores), **one fresh process per job**, forked from a forkserver that has
  already imported torch and rlaf. A fresh process isolates crashes (a
  segfault or an out-of-memory kill fails that job only) and leaves no state
  from earlier jobs, so a job computes exactly what a standalone
  :func:`rlaf_learn.train` does. A job process whose driver is gone stops.
- ``ray`` (:func:`run_ray`): the same :func:`execute` as Ray tasks
  (``num_cpus=1``), on a local Ray instance or an existing cluster
  (``address``). Ray is an optional extra (``pip install 'rlaf[ray]'``),
  imported only here.

Every job runs with one torch / BLAS thread, so ``workers`` jobs use
``workers`` cores. Scratch folders are named ``<job-slug>.<pid>``; one whose
process is gone (a SIGKILL leaves it behind) is removed by the next job or
driver that looks (:func:`sweep_scratch`).
"""

from __future__ import annotations

import contextlib
import io
import logging
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast, get_args

from rlaf_learn.experiments.grid import Job
from rlaf_learn.experiments.teacher import distil_run
from rlaf_learn.experiments.train import train
from rlaf_spec.errors import RlafError

__all__ = ["BACKENDS", "JOB_ENV", "Backend", "ExecuteFn", "JobOutcome", "execute", "run_local",
           "run_ray", "scratch_folder", "sweep_scratch"]

log = logging.getLogger(__name__)

Backend = Literal["local", "ray"]
BACKENDS: tuple[str, ...] = get_args(Backend)

#: Environment of every job: numerical libraries at one thread (so ``workers`` jobs use
#: ``workers`` cores) and matplotlib without a display.
JOB_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MPLBACKEND": "Agg"}

#: Seconds a job process gets to stop cleanly on an interrupt before it is killed.
STOP_GRACE_S = 10.0

#: Folders of a run that a finished job does not keep: the checkpoint only resumes an
#: interrupted run, and is most of a run's size (megabytes against kilobytes). Nor does it
#: keep hidden files (the run's lock file, temporary files).
DROPPED = ("checkpoint",)


@dataclass(frozen=True)
class JobOutcome:
    """What :func:`execute` returns: the run's files, or why it failed."""

    job: Job
    ok: bool
    files: dict[str, bytes] = field(default_factory=dict)
    """Every file the run wrote, by path relative to its folder."""
    error: str = ""
    """Empty when ``ok``; else the error: its first line is what the progress output shows."""
    log: str = ""
    """What the run logged, and the traceback of an unexpected exception."""
    wall_s: float = 0.0


#: A function that runs one job, as :func:`execute` does (module level, so it pickles):
#: the job, and the folder to put its scratch folder in (``None``: the system's temp folder).
ExecuteFn = Callable[[Job, "Path | None"], JobOutcome]


def scratch_folder(root: Path, job: Job, pid: int) -> Path:
    """The scratch folder of ``job`` run by process ``pid`` below ``root``."""
    return root / f"{job.slug}.{pid}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process has that pid
        return True
    return True


def sweep_scratch(root: Path) -> None:
    """Remove the scratch folders below ``root`` whose process is gone."""
    if not root.is_dir():
        return
    for p in root.iterdir():
        pid = p.name.rpartition(".")[2]
        if p.is_dir() and pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def _limit_threads() -> None:
    for k, v in JOB_ENV.items():
        os.environ.setdefault(k, v)
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(1)


def _read_tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] not in DROPPED
            and not p.name.startswith(".")}


@contextlib.contextmanager
def _captured_log(buf: io.StringIO) -> Iterator[None]:
    """What ``rlaf_learn`` logs (INFO and up) while the job runs, into ``buf``."""
    handler = logging.StreamHandler(buf)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("rlaf_learn")
    old = root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(old)


def _scratch_root(scratch_root: Path | None) -> Path:
    """``scratch_root``, or the default one below the temp dir. Per user: another user's
    folder of the same name would not be ours to write or sweep."""
    if scratch_root is not None:
        return Path(scratch_root)
    user = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"rlaf-scratch-{user}"


def execute(job: Job, scratch_root: Path | None = None) -> JobOutcome:
    """Train ``job.config`` in this process, into a scratch folder below ``scratch_root``.

    Never raises for a failed run: an :class:`~rlaf_spec.errors.RlafError`
    gives ``ok=False`` with its message as the error; any other exception its
    type and message, with the traceback in the log. The scratch folder is
    removed in every case but a kill (see :func:`sweep_scratch`).
    """
    _limit_threads()
    root = _scratch_root(scratch_root)
    root.mkdir(parents=True, exist_ok=True)
    sweep_scratch(root)
    run = scratch_folder(root, job, os.getpid())
    shutil.rmtree(run, ignore_errors=True)
    start = time.perf_counter()
    buf = io.StringIO()
    error, files = "", {}
    try:
        with _captured_log(buf):
            train(job.config, run)
            if job.distil:  # before the checkpoint with the teacher's Q-table is dropped
                distil_run(run, job.seed)
        files = _read_tree(run)
    except RlafError as exc:
        error = str(exc)
    except Exception as exc:
        error = f"{type(exc).__name__}: {exc}"
        buf.write(traceback.format_exc())
    finally:
        shutil.rmtree(run, ignore_errors=True)
    return JobOutcome(job, not error, files, error, buf.getvalue(),
                      time.perf_counter() - start)


# --- local backend ---------------------------------------------------------------------------

def _watch_driver(driver: int, scratch: Path) -> None:
    """End this job process when the driver is gone (killed with no chance to clean up).

    First as Ctrl-C would (training stops at its next chunk and the scratch
    folder is removed), then for good after a grace period, removing the scratch
    folder ``scratch`` itself (a loaded machine may not reach the next chunk in time).
    """
    while True:
        time.sleep(1.0)
        try:
            os.kill(driver, 0)
        except (ProcessLookupError, PermissionError):  # gone (or the pid reused by another user)
            break
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(STOP_GRACE_S)
    shutil.rmtree(scratch, ignore_errors=True)
    os._exit(1)


def _child(execute_fn: ExecuteFn, job: Job, scratch_root: Path | None,
           conn: multiprocessing.connection.Connection, driver: int) -> None:
    scratch = scratch_folder(_scratch_root(scratch_root), job, os.getpid())
    threading.Thread(target=_watch_driver, args=(driver, scratch), daemon=True).start()
    try:
        outcome = execute_fn(job, scratch_root)
    except BaseException as exc:  # an execute_fn that raises still reports
        outcome = JobOutcome(job, False, error=f"{type(exc).__name__}: {exc}",
                             log=traceback.format_exc())
    with contextlib.suppress(OSError):  # the driver is gone: nobody to tell
        conn.send(outcome)
        conn.close()


def _stop(procs: Sequence[Any]) -> None:
    """Stop job processes as Ctrl-C does (a clean exit), killing those that linger."""
    for proc in procs:
        if proc.is_alive() and proc.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, signal.SIGINT)
    deadline = time.monotonic() + STOP_GRACE_S
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join()


#: What the forkserver imports once, so that each job process starts with it loaded.
PRELOAD = ["rlaf_learn.experiments.backends", "torch", "matplotlib.figure",
           "matplotlib.backends.backend_agg"]


def _context(preload: bool) -> Any:
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" not in methods:  # pragma: no cover - Windows
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # Takes effect when the server starts (once per driver process).
    ctx.set_forkserver_preload(PRELOAD if preload else PRELOAD[:1])
    return ctx


def _cores() -> int:
    """The cores this process may run on (the affinity mask, where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


def run_local(jobs: Sequence[Job], workers: int | None = None,
              execute_fn: ExecuteFn = execute,
              scratch_root: Path | None = None) -> Iterator[JobOutcome]:
    """Run ``jobs``, each in a fresh process, at most ``workers`` at once; yield as they end.

    ``workers`` defaults to all cores. A process that dies without reporting
    (a crash, a kill) yields a failed outcome naming its exit code, and its
    scratch folder below ``scratch_root`` is removed. Leaving the iterator
    early (an interrupt) stops the running processes.
    """
    workers = max(1, workers or _cores())
    saved = {k: os.environ.get(k) for k in JOB_ENV}
    os.environ.update({k: os.environ.get(k) or v for k, v in JOB_ENV.items()})
    try:
        ctx = _context(preload=execute_fn is execute)
        todo = list(reversed(jobs))
        # reader end of each job's pipe -> (process, job, start time)
        running: dict[multiprocessing.connection.Connection, tuple[Any, Job, float]] = {}
        try:
            while todo or running:
                while todo and len(running) < workers:
                    job = todo.pop()
                    reader, writer = ctx.Pipe(duplex=False)
                    proc = ctx.Process(target=_child, daemon=True,
                                       args=(execute_fn, job, scratch_root, writer, os.getpid()))
                    proc.start()
                    writer.close()
                    running[reader] = (proc, job, time.perf_counter())
                for ready in multiprocessing.connection.wait(list(running)):
                    reader = cast(multiprocessing.connection.Connection, ready)
                    proc, job, start = running.pop(reader)
                    try:
                        outcome: JobOutcome = reader.recv()
                    except (EOFError, OSError):
                        proc.join()
                        if scratch_root is not None and proc.pid is not None:
                            shutil.rmtree(scratch_folder(scratch_root, job, proc.pid),
                                          ignore_errors=True)
                        outcome = JobOutcome(
                            job, False, error=f"job process died with exit code {proc.exitcode}",
                            wall_s=time.perf_counter() - start)
                    reader.close()
                    proc.join()
                    yield outcome
        finally:
            _stop([proc for proc, _, _ in running.values()])
    finally:
        for k, old in saved.items():
            if old is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = old


# --- Ray backend ------------------------------------------------------------------------------

def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise RlafError("the Ray backend needs Ray: pip install 'rlaf[ray]' "
                        "(or pip install 'ray>=2.9'), or use --backend local") from None
    return ray


def run_ray(jobs: Sequence[Job], address: str | None = None, workers: int | None = None,
            execute_fn: ExecuteFn = execute) -> Iterator[JobOutcome]:
    """Run ``jobs`` as Ray tasks (one CPU each); yield outcomes as they end.

    Uses the Ray instance this process is already connected to; else starts a
    local one (``address=None``) or joins the cluster at ``address`` (e.g.
    ``"auto"`` or ``"ray://head:10001"``), and shuts it down afterwards.
    ``workers`` caps the tasks in flight (default: all at once; Ray queues
    them on the free CPUs). Cluster nodes need rlaf installed; no shared
    filesystem is needed, since the files come back with the outcome (each
    task's scratch folder is in its node's temp folder).
    """
    ray = _import_ray()
    owned = not ray.is_initialized()
    if owned:
        # No runtime_env: Ray already gives a task of num_cpus=1 one OpenMP thread, and
        # execute() sets torch's; a runtime env would cost every worker a slow setup.
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(execute_fn)
    cap = workers or len(jobs)
    todo = list(reversed(jobs))
    running: dict[Any, tuple[Job, float]] = {}
    try:
        while todo or running:
            while todo and len(running) < cap:
                job = todo.pop()
                running[remote.remote(job, None)] = (job, time.perf_counter())
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                job, start = running.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as exc:  # the worker died or Ray failed the task
                    cause = getattr(exc, "cause", None) or exc
                    outcome = JobOutcome(job, False,
                                         error=f"Ray task failed: {type(cause).__name__}: {cause}",
                                         wall_s=time.perf_counter() - start)
                yield outcome
    finally:
        for ref in running:
            ray.cancel(ref, force=True)
        if owned:
            ray.shutdown()
