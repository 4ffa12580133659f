"""Labelling functions for MiniGrid (the ``minigrid`` package on PyPI), for rlaf's neural route.

A labeller maps ``(env, obs, info)`` to the set of propositions true in the
state the env is in; ``env`` is the unwrapped MiniGrid env, whose attributes
(``agent_pos``, ``carrying``, ``grid``) say it directly.

    rlaf train --env minigrid:MiniGrid-DoorKey-5x5-v0 --labeller minigrid_labels:doorkey \
        --spec doorkey.ltl --max-episode-steps 250 --method crm --out runs/doorkey

:func:`distance` is a distance function (``--distance-function
minigrid_labels:distance``): the fewest actions from the agent's current
position and heading to a state where a proposition holds, which ``online``'s
potential reads on the neural route.
"""

from __future__ import annotations

from collections import deque
from typing import Any

#: MiniGrid's headings as steps on the grid: 0 east (+x), 1 south (+y), 2 west, 3 north.
_HEADINGS = ((1, 0), (0, 1), (-1, 0), (0, -1))
#: Cells whose entry ends a MiniGrid episode: a way may end in one, never pass through it.
_TERMINAL = ("goal", "lava")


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


def distance(env: Any, prop: str) -> float:
    """The fewest actions (turn left, turn right, forward) from the agent's position and
    heading to a state where ``prop`` holds, around walls, lava and objects: ``goal``
    and ``lava`` are entered by a forward step, ``key`` is picked up (facing it, one more
    action) and ``door`` opened (facing it, one more; having the key is the spec's
    business). 0 where ``prop`` already holds. Where no way exists, ``4 * width * height``
    (the number of agent states), a finite cap larger than any real distance.
    """
    width, height, grid = env.width, env.height, env.grid
    if prop in _TERMINAL:
        here = _cell(env)
        if here is not None and here.type == prop:
            return 0.0
    elif prop == "key":
        if env.carrying is not None and env.carrying.type == "key":
            return 0.0
    elif prop == "door":
        if any(c is not None and c.type == "door" and c.is_open for c in grid.grid):
            return 0.0
    else:
        raise ValueError(f"no distance for {prop!r}; this function knows goal, lava, key, door")
    start = (int(env.agent_pos[0]), int(env.agent_pos[1]), int(env.agent_dir))
    seen = {start}
    todo = deque([(start, 0)])
    while todo:
        (x, y, h), d = todo.popleft()
        fx, fy = x + _HEADINGS[h][0], y + _HEADINGS[h][1]
        ahead = grid.get(fx, fy) if 0 <= fx < width and 0 <= fy < height else None
        if ahead is not None and ahead.type == prop:
            # goal, lava: the forward step enters it; key, door: pickup or toggle.
            return float(d + 1)
        moves = [(x, y, (h - 1) % 4), (x, y, (h + 1) % 4)]
        if 0 <= fx < width and 0 <= fy < height and (
                ahead is None or (ahead.can_overlap() and ahead.type not in _TERMINAL)):
            moves.append((fx, fy, h))
        for m in moves:
            if m not in seen:
                seen.add(m)
                todo.append((m, d + 1))
    return float(4 * width * height)
