"""``rlaf validate-scoring``: the scoring validation study on one env, into a folder.

Registered into the ``rlaf`` dispatcher (:mod:`rlaf_learn.cli`) by
:func:`register`. The flags are generated from
:class:`~rlaf_learn.experiments.validate_scoring.ValidationSettings` (one default,
declared there); :func:`~rlaf_learn.experiments.validate_scoring.validate_scoring`
does the work. On a terminal a bar shows the teacher's training and one the
study's stages; otherwise one log line per stage.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Callable

from rlaf_learn.cli.options import (
    Option,
    add_options,
    given_values,
    settings_from_args,
    settings_options,
)
from rlaf_learn.cli.progress import train_progress
from rlaf_learn.experiments.validate_scoring import ValidationSettings, validate_scoring
from rlaf_spec.errors import RlafError

__all__ = ["register"]

STAGES = ("teacher", "distil", "trajectories", "futures", "report")


def _options() -> list[Option]:
    return settings_options(ValidationSettings, "study")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``validate-scoring`` to the dispatcher's sub-commands."""
    p = sub.add_parser(
        "validate-scoring", help="check the DFA scores against ground truth (the paper's study)",
        description="Train a teacher on ENV_ID (or take --teacher-run), distil its automaton "
                    "transition values, roll out trajectories of varied quality and compare the "
                    "transition-value and subtask scores with the true return, the subgoals "
                    "completed and the teacher's future from each end point. Writes "
                    "DIR/report.md, results.json, trajectories.csv, transition_values.json and "
                    "scatter.png|svg.")
    p.add_argument("--env", metavar="ENV_ID", help="discrete env id, e.g. rlaf/DungeonQuest-v0")
    p.add_argument("--out", metavar="DIR", help="folder to write the study into")
    p.add_argument("--teacher-run", metavar="DIR",
                   help="a finished `rlaf train --out` folder on ENV_ID to use as the teacher "
                        "(default: train one into DIR/teacher)")
    add_options(p, _options())
    p.set_defaults(func=_validate)


def _stages(desc: str) -> tuple[Callable[[str], None], Callable[[], None]]:
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=len(STAGES), desc=desc, unit="stage", file=sys.stderr,
                   dynamic_ncols=True)
        seen: list[str] = []

        def show(name: str) -> None:
            if seen:
                bar.update(1)
            seen.append(name)
            bar.set_postfix(stage=name, refresh=True)

        def close() -> None:
            bar.update(bar.total - bar.n)
            bar.close()

        return show, close

    def line(name: str) -> None:
        print(f"{desc}: {name}", file=sys.stderr, flush=True)

    return line, lambda: None


def _validate(args: argparse.Namespace) -> int:
    if not args.env or not args.out:
        raise RlafError("`rlaf validate-scoring` needs --env ENV_ID and --out DIR")
    from rlaf_learn.envs.registry import entry

    if not entry(args.env).discrete:
        raise RlafError(f"{args.env} is continuous; the validation study needs a discrete env "
                        "(its teacher is tabular)")
    values = given_values(args, _options())
    settings = settings_from_args(ValidationSettings, values)
    if args.teacher_run and any(o.path[0] in ("teacher_method", "teacher_steps")
                                for o in values):
        raise RlafError("--teacher-method and --teacher-steps train a teacher; with "
                        "--teacher-run the given teacher is used: drop one of them")
    desc = f"validate-scoring {args.env.removeprefix('rlaf/')}"
    show, close = train_progress(f"teacher {settings.teacher_method}")
    stage, close_stages = _stages(desc)
    words = ["rlaf", "validate-scoring", "--env", args.env, "--out", args.out]
    if args.teacher_run:
        words += ["--teacher-run", args.teacher_run]
    for o, v in values.items():
        words += [o.flag, str(v)]
    command = " ".join(shlex.quote(w) for w in words)
    try:
        results = validate_scoring(args.env, args.out, settings, args.teacher_run, show, stage,
                                   command)
    finally:
        close()
        close_stages()
    tv = results["scores"]["transition_value_score"]
    keys = ("pearson_true_return", "spearman_subgoals", "pearson_future_success",
            "pearson_future_return", "future_success_above_median",
            "future_success_below_median", "mann_whitney_p")
    print(json.dumps({k: tv.get(k) for k in keys}))
    print(f"report: {args.out}/report.md", file=sys.stderr)
    return 0
