"""``python -m rlaf_learn.cli.reproduce`` (``make reproduce``): the paper's claims, from real runs.

Runs every study of :data:`rlaf_learn.experiments.reproduce.STUDIES` (or those
chosen) with :func:`rlaf_learn.experiments.reproduce.run_study`, resuming
finished jobs, then writes the studies' section of ``DOCS/results.md`` and
their figures. This module is the command line over the library: argv to
studies, and the terminal (the progress of :mod:`rlaf_learn.cli.progress`).

    python -m rlaf_learn.cli.reproduce [--out runs/reproduce] [--docs docs] [--studies all]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from rlaf_learn.cli.compare import parse_list
from rlaf_learn.cli.progress import compare_progress
from rlaf_learn.experiments.backends import BACKENDS
from rlaf_learn.experiments.reproduce import (
    ABLATIONS,
    STUDIES,
    results_section,
    run_study,
    write_results,
)
from rlaf_spec.errors import RlafError

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the studies (resuming), write ``results.md``; returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m rlaf_learn.cli.reproduce",
                                description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--out", default="runs/reproduce", help="where the runs go")
    p.add_argument("--docs", default="docs", help="docs folder (results.md, figures/results/)")
    p.add_argument("--studies", default="all", help="comma-separated study names, or all")
    p.add_argument("--seeds", type=int, help="override every study's number of seeds")
    p.add_argument("--envs", help="comma-separated subset of each study's envs")
    p.add_argument("--methods", help="comma-separated subset of each study's methods to run "
                   "(the report still covers every method; e.g. the ones a claim needs first)")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--workers", type=int, help="jobs at once (default: all cores)")
    p.add_argument("--address", help="Ray cluster address (with --backend ray)")
    p.add_argument("--overwrite", action="store_true",
                   help="rerun the jobs that finished with other settings")
    p.add_argument("--report-only", action="store_true",
                   help="write the report from the finished runs; run nothing")
    args = p.parse_args(argv)
    names = parse_list(args.studies)
    chosen = [s for s in STUDIES if args.studies == "all" or s.name in names]
    ablations = [a for a in ABLATIONS if args.studies == "all" or a.name in names]
    if not chosen and not ablations:
        p.error(f"no study named {args.studies!r}; known: "
                + ", ".join([s.name for s in STUDIES] + [a.name for a in ABLATIONS]))
    if args.seeds:
        chosen = [replace(s, seeds=args.seeds) for s in chosen]
        ablations = [replace(a, seeds=args.seeds) for a in ablations]
    if args.envs:
        keep = parse_list(args.envs)
        chosen = [replace(s, envs=tuple(e for e in s.envs if e in keep)) for s in chosen]
        chosen = [s for s in chosen if s.envs]
        ablations = [replace(a, envs=tuple(e for e in a.envs if e in keep)) for a in ablations]
    run_these = chosen
    if args.methods:
        keep_m = parse_list(args.methods)
        run_these = [replace(s, methods=tuple(m for m in s.methods if m in keep_m))
                     for s in chosen]
        run_these = [s for s in run_these if s.methods]
        ablations = [] if not args.report_only else ablations
    out = Path(args.out)
    failed = 0
    try:
        if not args.report_only:
            for study in [*run_these, *(s for a in ablations for s in a.studies())]:
                show, close = compare_progress(len(study.jobs()))
                try:
                    results = run_study(study, out, args.backend, args.workers, args.address,
                                        show, args.overwrite)
                finally:
                    close()
                failed += sum(r.status == "failed" for r in results)
        given = [a for a in (sys.argv[1:] if argv is None else argv) if a != "--report-only"]
        command = " ".join(["python -m rlaf_learn.cli.reproduce", *given])
        docs = Path(args.docs)
        section = results_section(chosen, out, docs / "figures" / "results", docs, command,
                                  ablations)
        path = write_results(docs / "results.md", section)
    except RlafError as exc:
        print(f"rlaf reproduce: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({failed} failed jobs)", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
