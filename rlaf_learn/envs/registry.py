"""The table of rlaf environments and their registration under ``rlaf/``.

Each entry records what gymnasium needs (entry point, keyword arguments, step
limit) and what rlaf needs besides: the task, whose default spec is the
shipped ``specs/<task>.ltl`` (:mod:`rlaf_spec.shipped`), and whether the env
is discrete (has a tabular model).
:func:`register_envs` runs when :mod:`rlaf_learn` is imported.

>>> import gymnasium as gym
>>> register_envs()
>>> gym.spec("rlaf/IronSword-v0").max_episode_steps
100
>>> spec_path("rlaf/IronSword-v0").name
'iron_sword.ltl'
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from rlaf_spec.errors import RlafError
from rlaf_spec.shipped import shipped_spec_path, specs_folder

__all__ = ["ENVS", "EnvEntry", "register_envs", "specs_dir", "spec_path", "entry", "env_ids"]


@dataclass(frozen=True)
class EnvEntry:
    """One registered environment: gymnasium's registration plus its task."""

    id: str
    entry_point: str
    task: str
    max_episode_steps: int
    discrete: bool
    description: str
    kwargs: dict[str, Any] = field(default_factory=dict)


_GRID = "rlaf_learn.envs.grid:GridWorld"
_CONT = "rlaf_learn.envs.continuous:ContinuousGridWorld"
_TASKS = (  # (name, task, steps small, steps student, steps continuous, what it is)
    ("IronSword", "iron_sword", 100, 500, 400,
     "wood, table, stone, table, iron, table in strict order"),
    ("DungeonQuest", "dungeon_quest", 150, 400, 500,
     "key then chest, shield any time, then the dragon"),
    ("BlindCraftsman", "blind_craftsman", 250, 600, 1000,
     "wood and factory alternately three times, then home"),
    ("BuildingBridge", "building_bridge", 150, 400, 500,
     "wood and iron in any order, then the factory"),
)


def _entries() -> dict[str, EnvEntry]:
    out: list[EnvEntry] = []
    for name, task, small, student, cont, what in _TASKS:
        out.append(EnvEntry(f"rlaf/{name}-v0", _GRID, task, small, True,
                            f"grid: {what}", {"layout": task}))
        out.append(EnvEntry(f"rlaf/{name}Student-v0", _GRID, task, student, True,
                            f"larger grid with more obstacles: {what}",
                            {"layout": f"{task}_student"}))
        out.append(EnvEntry(f"rlaf/{name}Continuous-v0", _CONT, task, cont, False,
                            f"point robot in the plane: {what}", {"layout": task}))
    out.append(EnvEntry(
        "rlaf/MountainCarCollection-v0", "rlaf_learn.envs.mountain_car:MountainCarCollection",
        "mountain_car_collection", 300, True,
        "1-D terrain with energy: power cell, sensor array, data crystal, base station"))
    out.append(EnvEntry(
        "rlaf/WarehouseRobotics-v0", "rlaf_learn.envs.warehouse:WarehouseRobotics",
        "warehouse_robotics", 500, False,
        "robot with battery: scanner from station, scan zone, return scanner, item, dock",
        {"max_steps": 500}))
    return {e.id: e for e in out}


#: Every rlaf environment, by gymnasium id.
ENVS: dict[str, EnvEntry] = _entries()


def env_ids(discrete: bool | None = None) -> list[str]:
    """All ids (or only the discrete / continuous ones), in table order."""
    return [i for i, e in ENVS.items() if discrete is None or e.discrete == discrete]


def entry(env_id: str) -> EnvEntry:
    """The table entry of ``env_id``; an unknown id raises ``RlafError`` listing the known ones."""
    try:
        return ENVS[env_id]
    except KeyError:
        raise RlafError(f"unknown environment {env_id!r}; known ids: "
                        + ", ".join(ENVS)) from None


def register_envs() -> None:
    """Register every entry with gymnasium (again is a no-op)."""
    for e in ENVS.values():
        if e.id not in gym.registry:
            gym.register(id=e.id, entry_point=e.entry_point, kwargs=dict(e.kwargs),
                         max_episode_steps=e.max_episode_steps)


def specs_dir() -> Path:
    """The folder of the shipped ``.ltl`` specs (package data of :mod:`rlaf_spec`)."""
    return specs_folder()


def spec_path(env_id: str) -> Path:
    """Path of the default spec of ``env_id``: the shipped spec of its task."""
    return shipped_spec_path(entry(env_id).task)
