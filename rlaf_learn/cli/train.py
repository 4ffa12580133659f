"""``rlaf train``: train an agent on an env from its spec, into a run folder.

Registered into the ``rlaf`` dispatcher (:mod:`rlaf_learn.cli`) by
:func:`register`. The library (:func:`rlaf_learn.experiments.train.train`) does the work;
this module owns the terminal: a tqdm bar when stderr is a terminal, a plain
log line every few seconds otherwise, and the signals: SIGINT (Ctrl-C) or
SIGTERM make the run write a checkpoint and exit with status 130, printing
the command that resumes it.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from rlaf_learn.cli.options import add_options, config_from_args, given_values, train_options
from rlaf_learn.cli.progress import train_progress
from rlaf_learn.experiments.config import choose_agent
from rlaf_learn.methods import METHODS
from rlaf_spec.errors import RlafError

__all__ = ["EXIT_INTERRUPTED", "StopFlag", "register", "stop_on_signals"]

EXIT_INTERRUPTED = 130


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``train`` to the dispatcher's sub-commands."""
    p = sub.add_parser(
        "train", help="train an agent from a spec",
        description="Train an agent on the product of an rlaf env and its spec (or of your "
                    "own env, with --labeller and --spec), with the reward of METHOD: "
                    "tabular Q-learning where the env has a tabular model (yours is "
                    "enumerated), else DQN (Discrete actions) or TD3 (Box actions); --agent "
                    "chooses. Writes DIR/config.json, "
                    "metrics.csv, eval.csv, summary.json, learning_curve.png and a checkpoint. "
                    "Every setting has a flag; those marked 'per env' default to the env's "
                    "own value (see docs/training.md).")
    p.add_argument("--env", metavar="ENV_ID",
                   help="an rlaf env id, e.g. rlaf/DungeonQuest-v0; or your own env, a "
                        "gymnasium id or package.module:Class, with --labeller and --spec "
                        "(docs/your-environment.md)")
    p.add_argument("--method", metavar="METHOD",
                   help="one of " + ", ".join(METHODS) + " (default: dynamic)")
    p.add_argument("--out", metavar="DIR", help="run folder to write")
    p.add_argument("--config", metavar="FILE",
                   help="start from a saved config.json (flags given here override it)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue the interrupted run in DIR with its saved config")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a run already in --out (never needed for an empty folder)")
    add_options(p, train_options())
    p.set_defaults(func=_train)


class StopFlag:
    """Set by SIGINT/SIGTERM; the runner checkpoints at the next chunk boundary (also the
    stop flag of ``rlaf transfer``)."""

    def __init__(self) -> None:
        self.signal: str | None = None

    def __call__(self) -> bool:
        return self.signal is not None


@contextmanager
def stop_on_signals(flag: StopFlag) -> Iterator[None]:
    """While in the block, SIGINT/SIGTERM set ``flag``; a second one stops at once."""

    def handler(signum: int, frame: FrameType | None) -> None:
        if flag.signal is not None:  # a second Ctrl-C: stop now
            raise KeyboardInterrupt
        flag.signal = signal.Signals(signum).name

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _train(args: argparse.Namespace) -> int:
    from rlaf_learn.experiments.run_files import read_json
    from rlaf_learn.experiments.train import TrainingInterrupted, resume, train

    flag = StopFlag()
    values = given_values(args, train_options())
    if args.resume:
        if values or args.env or args.method or args.config or args.out or args.overwrite:
            raise RlafError("--resume DIR continues a run with its saved settings; give it "
                            "alone (to change settings, start a new run with --config "
                            "DIR/config.json and the flags to change)")
        desc, out, agent = f"resume {args.resume}", args.resume, None
    else:
        if not args.out:
            raise RlafError("`rlaf train` needs --out DIR (or --resume DIR to continue a run)")
        base = None
        if args.config:  # a run folder stands for its config.json
            path = Path(args.config)
            if path.is_dir() and (path / "config.json").is_file():
                path = path / "config.json"
            base = read_json(path, "run configuration",
                             "give --config the config.json of an rlaf run")
            if not isinstance(base, dict):
                raise RlafError(f"{path}: expected a JSON object (the config.json of an rlaf "
                                f"run), got {type(base).__name__}")
        config = config_from_args(values, args.env, args.method, base,
                                  args.config or "command line")
        agent = choose_agent(config)  # "td3 (--agent auto: ...)"
        desc = f"{config.method} {config.env.removeprefix('rlaf/')} [{agent.split()[0]}]"
        out = args.out
    show, close = train_progress(desc)
    try:
        with stop_on_signals(flag):
            summary = (resume(out, show, flag) if args.resume
                       else train(config, out, show, flag, overwrite=args.overwrite))
    except TrainingInterrupted as exc:
        close()
        print(f"rlaf: {flag.signal or 'stop'}: checkpoint written at {exc.env_steps} env steps; "
              f"continue with: rlaf train --resume {exc.out_dir}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BaseException:
        close()
        raise
    close()
    keys = ("success_rate", "mean_length", "optimal_steps", "mean_true_return", "env_steps",
            "wall_s", "reward_model_s", "heldout_accuracy")
    print(json.dumps({k: summary.get(k) for k in keys if k in summary}))
    if agent is not None:
        print(f"agent: {agent}", file=sys.stderr)
    print(f"run folder: {out} (summary.json, metrics.csv, learning_curve.png)",
          file=sys.stderr)
    return 0
