"""``python -m rlaf_learn.cli.transfer_report DIR``: the transfer tables of a comparison folder.

Prints the Markdown of :func:`rlaf_learn.experiments.transfer_report.transfer_markdown`
over the finished runs of ``DIR`` (an ``rlaf compare --out`` folder whose
grid holds transfer methods and their methods without transfer): what
docs/results.md's "Transfer" section shows.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from rlaf_learn.experiments.curves import load_runs
from rlaf_learn.experiments.report import summarise
from rlaf_learn.experiments.transfer_report import transfer_markdown, transfer_tests
from rlaf_spec.errors import RlafError

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Print the tables; returns the exit status (2 with a one-line error)."""
    p = argparse.ArgumentParser(prog="python -m rlaf_learn.cli.transfer_report",
                                description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("runs", metavar="DIR", help="an `rlaf compare --out` folder")
    args = p.parse_args(argv)
    try:
        if not Path(args.runs).is_dir():
            raise RlafError(f"{args.runs} is not a folder; give the --out folder of an "
                            "`rlaf compare` with transfer methods")
        rows = summarise(load_runs(args.runs))
        if not transfer_tests(rows):
            raise RlafError(f"{args.runs} holds no finished runs of a transfer method and its "
                            "method without transfer (e.g. static-pref-plan and static)")
        lines = transfer_markdown(rows)
    except RlafError as exc:
        print(f"rlaf: error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
