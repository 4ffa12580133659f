"""The experiment runner: a grid of ``rlaf train`` jobs over envs, methods and seeds.

``rlaf compare`` builds the grid with :func:`job_grid` and hands it to
:func:`run_comparison`, which skips the jobs that already finished in the
output folder (so an interrupted comparison resumes), runs the rest on a
backend, and installs each run's files under ``DIR/<env-slug>/<method>/seed<k>/``.
:mod:`rlaf_learn.experiments.report` and :mod:`rlaf_learn.experiments.plots` read that layout back.

A job runs :func:`execute`: ``rlaf train`` in-process (``rlaf_learn.cli.main``)
into a scratch folder, whose files come back as bytes. The driver writes them
into the job folder, ``summary.json`` last and atomically, so "finished" is
simply "``summary.json`` is there and parses", whatever the backend, and a
Ray worker on another machine needs no shared filesystem.

Backends:

- ``local``: a pool of at most ``workers`` processes (default: all cores),
  **one fresh process per job**, forked from a forkserver that has already
  imported torch and rlaf. A fresh process isolates crashes (a segfault or an
  out-of-memory kill fails that job only) and leaves no state from earlier
  jobs, so a job computes exactly what a standalone ``rlaf train`` does; the
  preloaded forkserver makes the start cost milliseconds instead of the
  seconds that ``python -m rlaf_learn.cli train`` spends importing torch.
- ``ray``: the same :func:`execute` as Ray tasks (``num_cpus=1``), on a local
  Ray instance or an existing cluster (``address``). Ray is an optional extra
  (``pip install 'rlaf[ray]'``), imported only here.

Every job runs with one torch / BLAS thread, so ``workers`` jobs use
``workers`` cores. A failed job is reported (its error and log are kept in
``DIR/failed/``) and does not stop the others.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, cast

from rlaf_spec.errors import RlafError

__all__ = [
    "Job", "JobOutcome", "JobResult", "ExecuteFn", "BACKENDS", "JOB_ENV",
    "env_slug", "job_grid", "job_dir", "is_finished", "execute", "install", "code_version",
    "pending_jobs", "run_local", "run_ray", "run_comparison", "finished_jobs",
]

log = logging.getLogger(__name__)

BACKENDS = ("local", "ray")

#: Environment of every job: numerical libraries at one thread (so ``workers`` jobs use
#: ``workers`` cores) and matplotlib without a display.
JOB_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MPLBACKEND": "Agg"}

JOB_FILE = "job.json"
SUMMARY_FILE = "summary.json"
LOG_FILE = "train.log"

#: Seconds a job process gets to stop cleanly on an interrupt before it is killed.
STOP_GRACE_S = 10.0


def env_slug(env_id: str) -> str:
    """Folder name of an env id: the namespace separator becomes ``_``.

    >>> env_slug("rlaf/IronSword-v0")
    'rlaf_IronSword-v0'
    """
    return env_id.replace("/", "_")


@dataclass(frozen=True)
class Job:
    """One ``rlaf train`` run of a comparison."""

    env: str
    """Gymnasium id of the environment."""
    method: str
    """``--method`` of ``rlaf train``."""
    seed: int
    """``--seed``."""
    steps: int | None = None
    """``--steps``: the env-step budget (``None``: the env's train default)."""
    n_envs: int | None = None
    """``--envs``: parallel copies (``None``: the train default). Same for every method."""
    spec: str | None = None
    """``--spec`` (``None``: the env's shipped spec)."""
    extra: tuple[str, ...] = ()
    """Further ``rlaf train`` arguments, passed through verbatim."""

    @property
    def key(self) -> str:
        """``<env-slug>/<method>/seed<k>``: the job's folder below the comparison folder."""
        return f"{env_slug(self.env)}/{self.method}/seed{self.seed}"

    def train_argv(self, out: str | os.PathLike[str]) -> list[str]:
        """The ``rlaf`` arguments of this job, writing into ``out``.

        >>> Job("rlaf/IronSword-v0", "crm", 3, 1000).train_argv("o")
        ['train', '--env', 'rlaf/IronSword-v0', '--method', 'crm', '--seed', '3', '--steps', '1000', '--out', 'o']
        """  # noqa: E501
        argv = ["train", "--env", self.env, "--method", self.method, "--seed", str(self.seed),
                "--out", str(out)]
        if self.steps is not None:
            argv[7:7] = ["--steps", str(self.steps)]
        if self.n_envs is not None:
            argv += ["--envs", str(self.n_envs)]
        if self.spec is not None:
            argv += ["--spec", self.spec]
        return argv + list(self.extra)

    def to_json(self) -> dict[str, Any]:
        """The job as a JSON object (``extra`` as a list)."""
        d = asdict(self)
        d["extra"] = list(self.extra)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Job:
        """Inverse of :meth:`to_json` (other keys, such as ``code``, are ignored)."""
        names = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in d.items() if k in names}
        kwargs["extra"] = tuple(kwargs.get("extra", ()))
        return cls(**kwargs)


def job_grid(envs: Sequence[str], methods: Sequence[str], seeds: int | Sequence[int],
             steps: int | None = None, n_envs: int | None = None, spec: str | None = None,
             extra: Sequence[str] = ()) -> list[Job]:
    """Every (env, method, seed) job, env-major; an int ``seeds`` means seeds ``0..K-1``.

    >>> [j.key for j in job_grid(["rlaf/IronSword-v0"], ["known", "crm"], 2, 100)]
    ['rlaf_IronSword-v0/known/seed0', 'rlaf_IronSword-v0/known/seed1', \
'rlaf_IronSword-v0/crm/seed0', 'rlaf_IronSword-v0/crm/seed1']
    """
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    if not envs or not methods or not seed_list:
        raise RlafError("a comparison needs at least one env, one method and one seed")
    return [Job(e, m, s, steps, n_envs, spec, tuple(extra))
            for e in envs for m in methods for s in seed_list]


def job_dir(out: str | os.PathLike[str], job: Job) -> Path:
    """Where ``job``'s files live in the comparison folder ``out``."""
    return Path(out) / job.key


def is_finished(path: str | os.PathLike[str]) -> bool:
    """Whether the run folder ``path`` holds a ``summary.json`` that parses."""
    try:
        with open(Path(path) / SUMMARY_FILE, encoding="utf-8") as f:
            json.load(f)
    except (OSError, ValueError):
        return False
    return True


@dataclass(frozen=True)
class JobOutcome:
    """What :func:`execute` returns: the run's files, or why it failed."""

    job: Job
    ok: bool
    files: dict[str, bytes] = field(default_factory=dict)
    """Every file the run wrote, by path relative to its folder."""
    error: str = ""
    """Empty when ``ok``; else the error (exit status or exception, with traceback)."""
    log: str = ""
    """What the run printed (stdout and stderr)."""
    wall_s: float = 0.0


#: A function that runs one job, as :func:`execute` does (module level, so it pickles).
ExecuteFn = Callable[[Job], JobOutcome]


def _limit_threads() -> None:
    for k, v in JOB_ENV.items():
        os.environ.setdefault(k, v)
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(1)


#: Folders of a run that a finished job does not keep: the checkpoint only resumes an
#: interrupted run, and is most of a run's size (megabytes against kilobytes).
DROPPED = ("checkpoint",)


def _read_tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] not in DROPPED}


def execute(job: Job) -> JobOutcome:
    """Run ``rlaf train`` for ``job`` in this process, into a scratch folder.

    Never raises for a failed run: a non-zero exit status, an exception or a
    missing ``summary.json`` gives ``ok=False`` with the error.
    """
    from rlaf_learn import cli

    _limit_threads()
    start = time.perf_counter()
    buf = io.StringIO()
    with tempfile.TemporaryDirectory(prefix="rlaf-job-") as tmp:
        run = Path(tmp) / "run"
        error = ""
        try:
            with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
                status = cli.main(job.train_argv(run))
            if status != 0:
                lines = buf.getvalue().strip().splitlines()
                error = f"rlaf train exited with status {status}" + (
                    f": {lines[-1]}" if lines else "")
        except SystemExit as exc:  # argparse rejects the arguments
            lines = buf.getvalue().strip().splitlines()
            error = f"rlaf train exited with status {exc.code}" + (
                f": {lines[-1]}" if lines else "")
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            error = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        if not error and not is_finished(run):
            error = f"rlaf train wrote no parseable {SUMMARY_FILE}"
        files = _read_tree(run) if run.is_dir() and not error else {}
    return JobOutcome(job, not error, files, error, buf.getvalue(),
                      time.perf_counter() - start)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def code_version() -> str:
    """The code a run is made with: the git commit of the checkout (``-dirty`` when
    rlaf's sources have uncommitted changes), else the installed package version."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                              capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "rlaf_learn",
                                "rlaf_spec", "grammars", "specs"], cwd=root, text=True,
                               capture_output=True, check=True).stdout.strip()
        return head + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        from importlib.metadata import PackageNotFoundError, version

        try:
            return f"rlaf {version('rlaf')}"
        except PackageNotFoundError:
            return "unknown"


def install(out: str | os.PathLike[str], outcome: JobOutcome, code: str | None = None) -> Path:
    """Write a successful outcome's files into its job folder; ``summary.json`` last.

    ``job.json`` records the job and ``code`` (:func:`code_version` of the
    driver). A folder left by an interrupted run (no ``summary.json``) is
    replaced. A failed outcome goes to ``out/failed/<key>.txt`` (error, then
    log) instead.
    """
    out = Path(out)
    if not outcome.ok:
        path = out / "failed" / f"{outcome.job.key.replace('/', '__')}.txt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"{outcome.error}\n\n--- log ---\n{outcome.log}", encoding="utf-8")
        return path
    target = job_dir(out, outcome.job)
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    files = dict(outcome.files)
    summary = files.pop(SUMMARY_FILE)
    files[JOB_FILE] = json.dumps({**outcome.job.to_json(), "code": code or "unknown"},
                                 indent=2).encode()
    files[LOG_FILE] = outcome.log.encode()
    for name, data in files.items():
        p = target / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    _atomic_write(target / SUMMARY_FILE, summary)
    stale = out / "failed" / f"{outcome.job.key.replace('/', '__')}.txt"
    stale.unlink(missing_ok=True)
    return target


def pending_jobs(out: str | os.PathLike[str], jobs: Iterable[Job]) -> list[Job]:
    """The jobs of ``jobs`` not finished in ``out`` (in order)."""
    return [j for j in jobs if not is_finished(job_dir(out, j))]


def finished_jobs(out: str | os.PathLike[str]) -> list[Job]:
    """Every finished job in the comparison folder ``out`` (read from its ``job.json``).

    In the order of the last grid run there (``grid.json``), then any others by folder.
    """
    out = Path(out)
    jobs = []
    for path in sorted(out.glob(f"*/*/seed*/{JOB_FILE}")):
        if is_finished(path.parent):
            jobs.append(Job.from_json(json.loads(path.read_text(encoding="utf-8"))))
    grid = out / "grid.json"
    if grid.is_file():
        order = {j["env"] + "/" + j["method"] + "/" + str(j["seed"]): i for i, j in
                 enumerate(json.loads(grid.read_text(encoding="utf-8")))}
        jobs.sort(key=lambda j: order.get(f"{j.env}/{j.method}/{j.seed}", len(order)))
    return jobs


# --- local backend ---------------------------------------------------------------------------

def _watch_driver(driver: int) -> None:
    """End this job process when the driver is gone (killed with no chance to clean up).

    First as Ctrl-C would (``rlaf train`` stops at its next chunk and the
    scratch folder is removed), then for good after a grace period.
    """
    while True:
        time.sleep(1.0)
        try:
            os.kill(driver, 0)
        except (ProcessLookupError, PermissionError):  # gone (or the pid reused by another user)
            break
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(STOP_GRACE_S)
    os._exit(1)


def _child(execute_fn: ExecuteFn, job: Job,
           conn: multiprocessing.connection.Connection, driver: int) -> None:
    import threading

    threading.Thread(target=_watch_driver, args=(driver,), daemon=True).start()
    try:
        outcome = execute_fn(job)
    except BaseException as exc:  # an execute_fn that raises still reports
        outcome = JobOutcome(job, False, error=f"{type(exc).__name__}: {exc}\n"
                             + traceback.format_exc())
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
PRELOAD = ["rlaf_learn.experiments.compare", "rlaf_learn.cli", "rlaf_learn.experiments.train", "rlaf_learn.cli.train",
           "torch", "matplotlib.pyplot"]


def _context(preload: bool) -> Any:
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" not in methods:  # pragma: no cover - Windows
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # Takes effect when the server starts (once per driver process).
    ctx.set_forkserver_preload(PRELOAD if preload else ["rlaf_learn.experiments.compare"])
    return ctx


def _cores() -> int:
    """The cores this process may run on (the affinity mask, where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


def run_local(jobs: Sequence[Job], workers: int | None = None,
              execute_fn: ExecuteFn = execute) -> Iterator[JobOutcome]:
    """Run ``jobs``, each in a fresh process, at most ``workers`` at once; yield as they end.

    ``workers`` defaults to all cores. A process that dies without reporting
    (a crash, a kill) yields a failed outcome naming its exit code. Leaving
    the iterator early (an interrupt) terminates the running processes.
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
                    proc = ctx.Process(target=_child, args=(execute_fn, job, writer, os.getpid()),
                                       daemon=True)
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
    filesystem is needed, since the files come back with the outcome.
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
                running[remote.remote(job)] = (job, time.perf_counter())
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


# --- the comparison ---------------------------------------------------------------------------

@dataclass(frozen=True)
class JobResult:
    """How one job of a comparison went."""

    job: Job
    status: Literal["done", "skipped", "failed"]
    error: str = ""
    wall_s: float = 0.0


def run_comparison(jobs: Sequence[Job], out: str | os.PathLike[str],
                   backend: str = "local", workers: int | None = None,
                   address: str | None = None,
                   on_result: Callable[[JobResult], None] | None = None,
                   execute_fn: ExecuteFn = execute) -> list[JobResult]:
    """Run every job of ``jobs`` not yet finished in ``out``; return one result per job.

    Finished jobs come back as ``skipped`` (and are reported to ``on_result``
    first, before any job runs); the others as ``done`` or ``failed``, in the
    order they end. ``out/grid.json`` records the grid.
    """
    if backend not in BACKENDS:
        raise RlafError(f"unknown backend {backend!r}; use one of: {', '.join(BACKENDS)}")
    if len({j.key for j in jobs}) != len(jobs):
        raise RlafError("the grid lists a job twice (same env, method and seed)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "grid.json").write_text(json.dumps([j.to_json() for j in jobs], indent=1),
                                   encoding="utf-8")
    todo = pending_jobs(out, jobs)
    waiting = set(todo)
    results = [JobResult(j, "skipped") for j in jobs if j not in waiting]
    for r in results:
        if on_result:
            on_result(r)
    if not todo:
        return results
    if backend == "ray":
        outcomes = run_ray(todo, address, workers, execute_fn)
    else:
        if address is not None:
            raise RlafError("--address is for the Ray backend; add --backend ray")
        outcomes = run_local(todo, workers, execute_fn)
    code = code_version()
    try:
        for outcome in outcomes:
            install(out, outcome, code)
            r = JobResult(outcome.job, "done" if outcome.ok else "failed",
                          outcome.error.strip().splitlines()[0] if outcome.error else "",
                          outcome.wall_s)
            if r.status == "failed":
                log.info("job %s failed: %s", r.job.key, r.error)
            results.append(r)
            if on_result:
                on_result(r)
    finally:
        close = getattr(outcomes, "close", None)
        if close:
            close()
    return results
