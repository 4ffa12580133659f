"""The code version a run or a report is made with (recorded in ``job.json`` and reports)."""

from __future__ import annotations

import subprocess
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

__all__ = ["code_version"]


@cache
def code_version() -> str:
    """The git commit of the checkout (``-dirty`` when rlaf's sources have uncommitted
    changes), else the installed package version, else ``unknown``."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                              capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "rlaf_learn",
                                "rlaf_spec", "grammars", "specs"], cwd=root, text=True,
                               capture_output=True, check=True).stdout.strip()
        return head + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        try:
            return f"rlaf {version('rlaf')}"
        except PackageNotFoundError:
            return "unknown"
