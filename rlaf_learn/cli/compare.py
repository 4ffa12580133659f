"""``rlaf compare``: every (env, method, seed) as an ``rlaf train`` job, then the report.

Registered into the ``rlaf`` dispatcher (:mod:`rlaf_learn.cli`) by
:func:`register`. :mod:`rlaf_learn.experiments.compare` runs the grid (local process
pool or Ray), :mod:`rlaf_learn.experiments.report` and :mod:`rlaf_learn.experiments.plots` write
``summary.csv``, ``report.md`` and the figures. This module owns the
terminal: one progress bar for the whole grid on a terminal, one log line
per finished job otherwise. A rerun into the same ``--out`` skips the jobs
that finished; the exit status is 1 when a job failed (the report is still
written from the others), 130 on an interrupt.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
import time
from collections.abc import Callable
from types import FrameType
from typing import Any

__all__ = ["register", "parse_list"]


def parse_list(text: str) -> list[str]:
    """``"a, b,c"`` -> ``["a", "b", "c"]`` (empty items dropped)."""
    return [t.strip() for t in text.split(",") if t.strip()]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``compare`` to the dispatcher's sub-commands."""
    p = sub.add_parser(
        "compare", help="train every method on every env for K seeds; plots and a report",
        description="Run `rlaf train` for every (env, method, seed) into "
                    "OUT/<env>/<method>/seed<k>/, on all cores (--backend local) or on Ray "
                    "(--backend ray), skipping jobs that already finished there; then write "
                    "OUT/summary.csv, OUT/report.md and OUT/plots/<env>/*.png|svg. "
                    "See docs/experiments.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--env", required=True, metavar="ENV_ID[,ENV_ID...]",
                   help="discrete env ids, comma-separated")
    p.add_argument("--methods", default="all", metavar="LIST|all",
                   help="comma-separated methods of `rlaf train`, or all")
    p.add_argument("--seeds", type=int, default=5, metavar="K", help="seeds 0..K-1")
    p.add_argument("--steps", type=int, metavar="N",
                   help="env-step budget of every job (default: each env's train default)")
    p.add_argument("--envs", type=int, dest="n_envs", metavar="B",
                   help="parallel copies per job, the same for every method")
    p.add_argument("--spec", help=".ltl spec for every env (default: each env's own)")
    p.add_argument("--train-args", default="", metavar="ARGS",
                   help="further `rlaf train` options for every job, e.g. '--segments 500'")
    p.add_argument("--out", required=True, metavar="DIR", help="comparison folder")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool, or Ray tasks (pip install 'rlaf[ray]')")
    p.add_argument("--workers", type=int, metavar="W",
                   help="jobs at once (local default: all cores; ray default: as Ray schedules)")
    p.add_argument("--address", metavar="ADDR",
                   help="Ray cluster to join (e.g. auto, ray://head:10001); "
                        "default: a local Ray instance")
    p.add_argument("--no-plots", action="store_true", help="write the report without figures")
    p.set_defaults(func=_compare)


def _grid(args: argparse.Namespace) -> list[Any]:
    from rlaf_learn.experiments.compare import job_grid
    from rlaf_learn.envs.registry import ENVS, entry
    from rlaf_learn.methods import METHODS, get_method
    from rlaf_spec.errors import RlafError

    envs = parse_list(args.env)
    for e in envs:
        if not entry(e).discrete:
            raise RlafError(f"{e} is continuous; `rlaf compare` runs `rlaf train`, which trains "
                            "the discrete envs: "
                            + ", ".join(i for i, x in ENVS.items() if x.discrete))
    methods = list(METHODS) if args.methods.strip() == "all" else parse_list(args.methods)
    for m in methods:
        get_method(m)  # an unknown name raises, listing the known ones
    if args.seeds < 1:
        raise RlafError(f"--seeds {args.seeds}: need at least one seed")
    if args.workers is not None and args.workers < 1:
        raise RlafError(f"--workers {args.workers}: need at least one worker")
    return job_grid(envs, methods, args.seeds, args.steps, args.n_envs, args.spec,
                    shlex.split(args.train_args))


def _reporter(total: int) -> tuple[Callable[[Any], None], Callable[[], None]]:
    """A per-job callback and its closer: a tqdm bar on a terminal, log lines otherwise."""
    counts = {"done": 0, "skipped": 0, "failed": 0}
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, desc="compare", unit="job", file=sys.stderr,
                   dynamic_ncols=True)

        def show(r: Any) -> None:
            counts[r.status] += 1
            bar.update(1)
            bar.set_postfix(skipped=counts["skipped"], failed=counts["failed"],
                            last=r.job.key, refresh=True)

        return show, bar.close
    t0 = time.monotonic()

    def line(r: Any) -> None:
        counts[r.status] += 1
        n = sum(counts.values())
        if r.status == "skipped":  # the final count says how many
            return
        wall = f" in {r.wall_s:.1f} s" if r.status != "skipped" else ""
        err = f": {r.error}" if r.error else ""
        print(f"rlaf compare: [{n}/{total}] {r.status} {r.job.key}{wall}{err} "
              f"({time.monotonic() - t0:.0f} s)", file=sys.stderr, flush=True)

    return line, lambda: None


def _interrupt_on_sigterm() -> Callable[[], None]:
    """Turn SIGTERM into KeyboardInterrupt, so running jobs are stopped; returns the undo."""
    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)

    def undo() -> None:
        signal.signal(signal.SIGTERM, old)

    return undo


def _compare(args: argparse.Namespace) -> int:
    from rlaf_learn.experiments.compare import is_finished, job_dir, run_comparison
    from rlaf_learn.experiments.report import write_report

    jobs = _grid(args)
    show, close = _reporter(len(jobs))
    undo = _interrupt_on_sigterm()
    try:
        results = run_comparison(jobs, args.out, backend=args.backend, workers=args.workers,
                                 address=args.address, on_result=show)
    finally:
        close()
        undo()
    count = {s: sum(r.status == s for r in results) for s in ("done", "skipped", "failed")}
    print(f"rlaf compare: {count['done']} jobs run, {count['skipped']} already finished, "
          f"{count['failed']} failed", file=sys.stderr)
    for r in results:
        if r.status == "failed":
            print(f"  failed {r.job.key}: {r.error}", file=sys.stderr)
    if count["failed"]:
        print(f"  errors and logs: {args.out}/failed/; rerun the same command to retry "
              "only the missing jobs", file=sys.stderr)
    finished = [j for j in jobs if is_finished(job_dir(args.out, j))]
    if finished:
        report = write_report(args.out, finished, plots=not args.no_plots)
        print(f"report: {report}; table: {report.parent / 'summary.csv'}", file=sys.stderr)
    return 1 if count["failed"] else 0
