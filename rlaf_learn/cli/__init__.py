"""The `rlaf` command line: one dispatcher, commands contributed by modules.

Each module in :data:`COMMAND_MODULES` has ``register(subparsers)``, which adds
its sub-commands with ``set_defaults(func=handler)``; a handler takes the
parsed arguments and returns the exit status. A user's mistake raises an
:class:`~rlaf_spec.errors.RlafError`; the dispatcher prints it (with file,
line, column and caret for a :class:`~rlaf_spec.errors.SpecError`) and exits
with status 2 instead of showing a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from rlaf_spec.errors import RlafError, SpecError

#: Modules that contribute sub-commands, in the order `rlaf --help` lists them.
COMMAND_MODULES = (
    "rlaf_spec.cli",
    "rlaf_learn.cli.envs",
    "rlaf_learn.cli.train",
    "rlaf_learn.cli.compare",
)

EXIT_USER_ERROR = 2


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser with every registered sub-command."""
    parser = argparse.ArgumentParser(
        prog="rlaf",
        description="Reinforcement Learning from Automaton Feedback: LTLf specs -> DFAs -> agents.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:  # a real missing dependency, not an absent module
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `rlaf` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except SpecError as exc:
        print(exc.format(), file=sys.stderr)
        return EXIT_USER_ERROR
    except RlafError as exc:
        print(f"rlaf: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("rlaf: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`rlaf envs --json | head`): not an error of ours.
        # Point stdout at devnull so the interpreter's final flush stays quiet.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
