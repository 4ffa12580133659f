"""The `rlaf` command line: one dispatcher, commands contributed by modules.

Each module in :data:`COMMAND_MODULES` has ``register(subparsers)``, which adds
its sub-commands with ``set_defaults(func=handler)``; a handler takes the
parsed arguments and returns the exit status. A user's mistake raises an
:class:`~rlaf_spec.errors.RlafError`; the dispatcher prints it (with file,
line, column and caret for a :class:`~rlaf_spec.errors.SpecError`) and exits
with status 2 instead of showing a traceback. Argument errors (a bad integer,
an unknown flag) are one line ``rlaf CMD: error: ...`` with status 2 too,
without the usage block; ``--help`` shows it. The library's warnings are
shown as ``rlaf: warning: ...``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn, TextIO

import rlaf_learn
import rlaf_spec
from rlaf_spec.errors import RlafError, SpecError

#: Modules that contribute sub-commands, in the order `rlaf --help` lists them.
COMMAND_MODULES = (
    "rlaf_spec.cli",
    "rlaf_learn.cli.envs",
    "rlaf_learn.cli.train",
    "rlaf_learn.cli.compare",
    "rlaf_learn.cli.transfer",
    "rlaf_learn.cli.validate",
)

EXIT_USER_ERROR = 2


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, not the usage block and a line."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {message} (see `{self.prog} "
                                   "--help`)\n")


class _StderrHandler(logging.Handler):
    """Log records as ``rlaf: warning: ...`` on whatever ``sys.stderr`` is now."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"rlaf: {record.levelname.lower()}: {record.getMessage()}", file=sys.stderr)


#: The standard library's own warning printer (what is installed unless someone, e.g.
#: a test recording warnings, has put another in its place).
_default_showwarning = getattr(warnings, "_showwarning_orig", warnings.showwarning)
_PACKAGES = tuple(str(Path(m.__file__).parent) for m in (rlaf_learn, rlaf_spec)
                  if m.__file__ is not None)


def _show_warning(message: Warning | str, category: type[Warning], filename: str,
                  lineno: int, file: TextIO | None = None, line: str | None = None) -> None:
    """rlaf's own warnings (e.g. dropped observation parts) as ``rlaf: warning:`` lines,
    like its log warnings; everyone else's as Python shows them."""
    if filename.startswith(_PACKAGES):
        print(f"rlaf: warning: {message}", file=file or sys.stderr)
    else:
        _default_showwarning(message, category, filename, lineno, file, line)


def _configure_logging() -> None:
    # The library logs and never prints (house style); the CLI shows its warnings.
    if warnings.showwarning is _default_showwarning:  # never replace a recorder
        warnings.showwarning = _show_warning
    root = logging.getLogger("rlaf_learn")
    if not any(isinstance(h, _StderrHandler) for h in root.handlers):
        root.addHandler(_StderrHandler(logging.WARNING))
        if root.level == logging.NOTSET:
            root.setLevel(logging.WARNING)


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser with every registered sub-command (they inherit its class)."""
    parser = Parser(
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
    args, extra = parser.parse_known_args(argv)
    if extra:  # reported by the sub-command that was given them, as argparse would not
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    _configure_logging()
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
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except MemoryError:
        print("rlaf: error: out of memory: the settings ask for more than this machine has "
              "(fewer parallel copies --envs, segments or episodes)", file=sys.stderr)
        return EXIT_USER_ERROR
    except OSError as exc:
        # The machine's refusal (a full disk, a file that vanished) reaching us outside the
        # places that name it: still one line, and which file.
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"rlaf: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
