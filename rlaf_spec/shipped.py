"""The shipped tasks: the `.ltl` specs installed with rlaf_spec, found by task name.

The repo keeps its specs in the top-level ``specs/`` folder; the package sees
that folder as its data ``rlaf_spec/specs`` (a symlink in the source tree,
real files in the wheel), so one lookup through :mod:`importlib.resources`
serves a source checkout, an editable install and an installed wheel alike,
from any working directory. ``rlaf check NAME`` and the environments' default
specs both come through here.

>>> shipped_tasks()[:3]
('blind_craftsman', 'building_bridge', 'dungeon_quest')
>>> shipped_spec("dungeon_quest").dfa.states
7
>>> shipped_spec_path("iron_sword").name
'iron_sword.ltl'
"""

from __future__ import annotations

import argparse
import re
from importlib import resources
from pathlib import Path

from rlaf_spec.compile import DEFAULT_MAX_STATES
from rlaf_spec.errors import SpecError
from rlaf_spec.spec import Spec, load_spec

__all__ = ["shipped_spec", "shipped_spec_path", "shipped_tasks", "spec_argument", "specs_folder"]

#: What a task name looks like (``task NAME`` in a spec): no suffix, no folder.
TASK_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def specs_folder() -> Path:
    """The folder of the shipped ``.ltl`` files (inside the installed package)."""
    # pip installs packages as plain files, so the resource is a real path.
    return Path(str(resources.files("rlaf_spec") / "specs"))


def shipped_tasks() -> tuple[str, ...]:
    """The names of the shipped tasks, sorted."""
    return tuple(sorted(p.stem for p in specs_folder().glob("*.ltl")))


def shipped_spec_path(task: str) -> Path:
    """The file of the shipped task ``task``; an unknown name raises :class:`SpecError`."""
    path = specs_folder() / f"{task}.ltl"
    if not (TASK_NAME.fullmatch(task) and path.is_file()):
        raise SpecError(f"no shipped task named {task!r}",
                        hint="shipped tasks: " + ", ".join(shipped_tasks()))
    return path


def shipped_spec(task: str, *, max_states: int = DEFAULT_MAX_STATES) -> Spec:
    """The :class:`Spec` of the shipped task ``task`` (compiled on first use of ``.dfa``)."""
    return load_spec(shipped_spec_path(task), max_states=max_states)


def spec_argument(text: str) -> str:
    """A command line's ``SPEC`` argument as a path: a file, or a shipped task's name.

    An existing file wins; a bare name (no folder, no suffix) that is not a
    file names a shipped task. For ``argparse``'s ``type=``: an unknown bare
    name is an ``ArgumentTypeError`` that lists the shipped tasks.
    """
    if Path(text).exists() or not TASK_NAME.fullmatch(text):
        return text
    try:
        return str(shipped_spec_path(text))
    except SpecError:
        raise argparse.ArgumentTypeError(
            f"no spec file {text!r} and no shipped task of that name; shipped tasks: "
            + ", ".join(shipped_tasks())) from None
