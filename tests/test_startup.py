"""Start-up cost: the commands that need no learned reward never import torch.

Each command runs in a fresh interpreter with ``-X importtime``, whose report
(on stderr) names every module imported, so the check sees the real command
line, not a test process that has imported torch already.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def imported_modules(args: list[str], cwd: Path) -> set[str]:
    """The modules ``rlaf ARGS`` imports (a fresh ``python -X importtime -m rlaf_learn.cli``)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "rlaf_learn.cli", *args],
                          cwd=cwd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    names = {line.rsplit("|", 1)[1].strip() for line in done.stderr.splitlines()
             if line.startswith("import time:") and "|" in line}
    assert "rlaf_learn.cli" in names  # the report was read
    return names


def _torch(names: set[str]) -> list[str]:
    return sorted(n for n in names if n == "torch" or n.startswith("torch."))


@pytest.mark.parametrize("args", [
    ["--help"],
    ["check", "specs/dungeon_quest.ltl"],
    ["check", "dungeon_quest"],
    ["compile", "specs/iron_sword.ltl", "--format", "json"],
    ["envs"],
], ids=" ".join)
def test_spec_commands_import_no_torch(args: list[str]) -> None:
    assert _torch(imported_modules(args, ROOT)) == []


def test_known_reward_training_imports_no_torch(tmp_path: Path) -> None:
    # The budget does not change what is imported; a short run keeps the test quick.
    names = imported_modules(["train", "--env", "rlaf/IronSword-v0", "--method", "known",
                              "--steps", "20000", "--envs", "16", "--out", "run"], tmp_path)
    assert _torch(names) == []
    assert (tmp_path / "run" / "summary.json").is_file()


def test_learned_reward_does_import_torch(tmp_path: Path) -> None:
    """The oracle of the checks above: the same report does see torch when it is used."""
    names = imported_modules(["train", "--env", "rlaf/IronSword-v0", "--method", "dynamic",
                              "--steps", "30000", "--envs", "16", "--round-segments", "40",
                              "--round-steps", "4096", "--out", "run"], tmp_path)
    assert "torch" in names
