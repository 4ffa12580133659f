"""Labelling functions for MiniGrid (the ``minigrid`` package on PyPI), for rlaf's neural route.

A labeller maps ``(env, obs, info)`` to the set of propositions true in the
state the env is in; ``env`` is the unwrapped MiniGrid env, whose attributes
(``agent_pos``, ``carrying``, ``grid``) say it directly.

    rlaf train --env minigrid:MiniGrid-DoorKey-5x5-v0 --labeller minigrid_labels:doorkey \
        --spec doorkey.ltl --max-episode-steps 250 --method crm --out runs/doorkey
"""

from __future__ import annotations

from typing import Any


def _cell(env: Any) -> Any:
    return env.grid.get(*env.agent_pos)


def goal(env: Any, obs: Any, info: dict[str, Any]) -> set[str]:
    """``goal``: the agent stands on the green goal square."""
    cell = _cell(env)
    return {"goal"} if cell is not None and cell.type == "goal" else set()


def doorkey(env: Any, obs: Any, info: dict[str, Any]) -> set[str]:
    """``key``: the agent carries the key; ``door``: the door is open; ``goal``: as above."""
    out = goal(env, obs, info)
    if env.carrying is not None and env.carrying.type == "key":
        out.add("key")
    if any(c is not None and c.type == "door" and c.is_open for c in env.grid.grid):
        out.add("door")
    return out


def lava_goal(env: Any, obs: Any, info: dict[str, Any]) -> set[str]:
    """``lava``: the agent stands in lava (which ends a MiniGrid episode); ``goal``: as above."""
    out = goal(env, obs, info)
    cell = _cell(env)
    if cell is not None and cell.type == "lava":
        out.add("lava")
    return out
