"""Comparison speed: a grid of `rlaf train` jobs on the local backend, parallel vs one by one.

The grid is the four teacher grid worlds x every discrete method x K seeds
(default 10: 280 jobs) at each env's default budget. Measured:

- **parallel**: :func:`rlaf_learn.experiments.compare.run_comparison` with ``--workers W``
  (default 2), into a fresh folder;
- **sequential**: the same jobs with ``workers=1`` (the same machinery, one
  after another), into another fresh folder;
- **plain**: a sample of the same jobs as separate ``rlaf train --config``
  processes, one after another, as a shell loop would run them (each pays
  the interpreter and torch import); its total is extrapolated to the grid.

It also checks that the parallel and sequential runs wrote identical
``metrics.csv`` files. Usage::

    .venv/bin/python benchmarks/compare_bench.py [--seeds 10] [--workers 2] \\
        [--plain-sample 14] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rlaf_learn.experiments.compare import run_comparison
from rlaf_learn.experiments.grid import Job, grid, job_dir
from rlaf_learn.experiments.train import TrainConfig

TEACHERS = ("rlaf/IronSword-v0", "rlaf/DungeonQuest-v0", "rlaf/BlindCraftsman-v0",
            "rlaf/BuildingBridge-v0")


def timed_grid(jobs: list[Job], out: Path, workers: int) -> tuple[float, int]:
    """Wall seconds to run ``jobs`` into the empty folder ``out``, and the failures."""
    t0 = time.perf_counter()
    results = run_comparison(jobs, out, workers=workers)
    return time.perf_counter() - t0, sum(r.status == "failed" for r in results)


def timed_plain(jobs: list[Job], out: Path) -> float:
    """Wall seconds to run ``jobs`` as separate ``rlaf train`` processes, one by one."""
    configs = out / "configs"
    configs.mkdir(parents=True)
    argvs = []
    for j in jobs:  # each job's whole config, as `rlaf train --config` reruns it
        path = configs / f"{j.slug}.json"
        path.write_text(json.dumps(j.config.to_json()))
        argvs.append([sys.executable, "-m", "rlaf_learn.cli", "train", "--config", str(path),
                      "--out", str(out / j.key)])
    t0 = time.perf_counter()
    for argv in argvs:
        subprocess.run(argv, check=True, capture_output=True)
    return time.perf_counter() - t0


def _burn(n: int) -> float:
    """Seconds of a pure-Python loop of ``n`` steps (one core, no memory traffic)."""
    t0 = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t0


def machine_scaling(workers: int, n: int = 20_000_000) -> float:
    """How much faster ``workers`` CPU-bound processes finish than one after another.

    The ceiling any process pool can reach on this machine (virtual cores may
    share a physical one).
    """
    import multiprocessing

    alone = _burn(n)
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        t0 = time.perf_counter()
        pool.map(_burn, [n] * workers)
        together = time.perf_counter() - t0
    return workers * alone / together


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--methods", default="known,shaping,rm,crm,lpopl,static,dynamic")
    p.add_argument("--plain-sample", type=int, default=14,
                   help="jobs run as plain `rlaf train` processes (0: skip)")
    p.add_argument("--skip-sequential", action="store_true")
    p.add_argument("--out", help="write the Markdown result here")
    p.add_argument("--probe-only", action="store_true",
                   help="only measure the machine's own scaling to --workers processes")
    args = p.parse_args()
    ceiling = machine_scaling(args.workers)
    print(f"machine: {args.workers} CPU-bound processes at once run {ceiling:.2f}x as fast "
          "as one after another", flush=True)
    if args.probe_only:
        return
    methods = args.methods.split(",")
    jobs = grid(TrainConfig(TEACHERS[0]), TEACHERS, methods, args.seeds)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    with tempfile.TemporaryDirectory(prefix="rlaf-bench-") as tmp:
        root = Path(tmp)
        par, par_failed = timed_grid(jobs, root / "parallel", args.workers)
        print(f"parallel ({args.workers} workers): {par:.1f} s for {len(jobs)} jobs, "
              f"{par_failed} failed", flush=True)
        seq = seq_failed = None
        same = None
        if not args.skip_sequential:
            seq, seq_failed = timed_grid(jobs, root / "sequential", 1)
            print(f"sequential (1 worker): {seq:.1f} s, {seq_failed} failed", flush=True)
            same = all((job_dir(root / "parallel", j) / "metrics.csv").read_bytes()
                       == (job_dir(root / "sequential", j) / "metrics.csv").read_bytes()
                       for j in jobs)
        plain = None
        sample: list[Job] = []
        if args.plain_sample:
            # every method on each env in turn, so the sample mixes cheap and costly jobs
            step = max(1, len(jobs) // args.plain_sample)
            sample = jobs[::step][:args.plain_sample]
            plain = timed_plain(sample, root / "plain")
            print(f"plain `rlaf train` one by one: {plain:.1f} s for {len(sample)} jobs",
                  flush=True)
        load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines = [
        "## Comparison runner",
        "",
        f"Measured by `benchmarks/compare_bench.py --seeds {args.seeds} --workers "
        f"{args.workers}` on {os.cpu_count()} cores ({platform.machine()}, Python "
        f"{platform.python_version()}); load average {load:.1f} before, {load_end:.1f} "
        "after. Grid: the four teacher grid worlds x "
        f"{len(methods)} methods x {args.seeds} seeds = {len(jobs)} `rlaf train` jobs at "
        "each env's default budget, local backend.",
        "",
        "| run | wall time | per job | speed-up |",
        "|---|---:|---:|---:|",
        f"| parallel, {args.workers} workers | {par / 60:.1f} min | {par / len(jobs):.2f} s | "
        + (f"{seq / par:.2f}x |" if seq else "- |"),
    ]
    if seq:
        lines.append(f"| one after another (same runner, 1 worker) | {seq / 60:.1f} min | "
                     f"{seq / len(jobs):.2f} s | 1.00x |")
    if plain is not None and sample:
        per = plain / len(sample)
        lines.append(f"| plain `rlaf train` processes, one by one ({len(sample)} sampled, "
                     f"extrapolated) | {per * len(jobs) / 60:.1f} min | {per:.2f} s | "
                     + (f"{seq / (per * len(jobs)):.2f}x |" if seq else "- |"))
    lines += ["", f"The machine's own ceiling: {args.workers} CPU-bound pure-Python processes "
              f"at once finish {ceiling:.2f}x as fast as one after another."]
    if same is not None:
        lines += ["", "Parallel and sequential runs wrote identical `metrics.csv` files: "
                  f"{'yes' if same else 'NO'}."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
