"""Progress on the terminal: a tqdm bar when stderr is a terminal, plain log lines otherwise.

The library reports progress through callbacks (``progress`` of
:func:`rlaf_learn.train`, ``on_result`` of :func:`rlaf_learn.compare`); these
build the callbacks that ``rlaf train``, ``rlaf compare``, the demo and the
reproduction show. Each returns ``(callback, close)``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from rlaf_learn.experiments.compare import JobResult
from rlaf_learn.experiments.train import Progress

__all__ = ["compare_progress", "train_progress"]


def train_progress(desc: str) -> tuple[Callable[[Progress], None], Callable[[], None]]:
    """Progress of one training run: a bar of env steps, or a line every 5 s and at the end."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=None, desc=desc, unit="step", unit_scale=True, file=sys.stderr,
                   dynamic_ncols=True)

        def show(p: Progress) -> None:
            if bar.total != p.budget:
                bar.total = p.budget
            bar.update(p.env_steps - bar.n)
            bar.set_postfix(eval_success=f"{p.eval_success:.2f}",
                            eval_len=f"{p.eval_length:.0f}", refresh=False)

        return show, bar.close
    last = [0.0]

    def line(p: Progress) -> None:
        now = time.monotonic()
        if now - last[0] >= 5.0 or p.env_steps >= p.budget:
            last[0] = now
            print(f"{desc}: {p.env_steps}/{p.budget} env steps, {p.episodes} episodes, "
                  f"greedy success {p.eval_success:.2f}, length {p.eval_length:.1f}",
                  file=sys.stderr, flush=True)

    return line, lambda: None


def compare_progress(total: int) -> tuple[Callable[[JobResult], None], Callable[[], None]]:
    """Progress of a comparison of ``total`` jobs: a bar of jobs, or a line per finished job."""
    counts = {"done": 0, "skipped": 0, "failed": 0}
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, desc="compare", unit="job", file=sys.stderr,
                   dynamic_ncols=True)

        def show(r: JobResult) -> None:
            counts[r.status] += 1
            bar.update(1)
            bar.set_postfix(skipped=counts["skipped"], failed=counts["failed"],
                            last=r.job.key, refresh=True)

        return show, bar.close
    t0 = time.monotonic()

    def line(r: JobResult) -> None:
        counts[r.status] += 1
        n = sum(counts.values())
        if r.status == "skipped":  # the final count says how many
            return
        err = f": {r.error}" if r.error else ""
        print(f"rlaf compare: [{n}/{total}] {r.status} {r.job.key} in {r.wall_s:.1f} s{err} "
              f"({time.monotonic() - t0:.0f} s)", file=sys.stderr, flush=True)

    return line, lambda: None
