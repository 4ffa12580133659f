"""The continuous versions of the grid tasks: a point moving in the plane.

The layout of the small grid becomes a ``width x height`` rectangle of unit
squares; the agent is a point at real coordinates ``(x, y)`` (``x`` along a
row, ``y`` down the rows, so cell ``(row, col)`` is ``[col, col+1) x [row,
row+1)``). The action is a velocity in ``[-1, 1]^2``, scaled by ``speed``
(cells per step). The move is applied one axis at a time; an axis that would
enter an obstacle or leave the rectangle stops at its edge, so the agent
slides along walls. A proposition holds within ``radius`` of the centre of one
of its cells (``radius < 0.5``, so at most one holds at a time), and
``distance(prop)`` is the Euclidean distance to the nearest such disc.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from rlaf_learn.envs.base import LabelledEnv
from rlaf_learn.envs.grid import grid_model
from rlaf_learn.envs.layouts import Layout, draw_disc, draw_layout, draw_text, parse_layout
from rlaf_spec.errors import RlafError

__all__ = ["ContinuousGridWorld", "velocity_plan"]


def velocity_plan(grid_actions: list[int], speed: float = 0.25) -> list[np.ndarray]:
    """Velocity actions that replay a grid plan (moves 0..3) cell centre to cell centre.

    Each grid move becomes ``1 / speed`` full-speed steps along its axis, so a
    plan found by :func:`rlaf_learn.tasks.solve.optimal_plan` on the grid version
    gives an upper bound on the steps the continuous version needs.
    """
    per_move = round(1 / speed)
    if abs(per_move * speed - 1) > 1e-9:
        raise ValueError(f"speed={speed}: 1 / speed must be a whole number of steps")
    unit = {0: (-1.0, 0.0), 1: (0.0, 1.0), 2: (1.0, 0.0), 3: (0.0, -1.0)}
    return [np.array(unit[a], dtype=np.float32) for a in grid_actions for _ in range(per_move)]


class ContinuousGridWorld(LabelledEnv):
    """A point robot on a grid layout (``LAYOUTS[layout]``) with continuous moves.

    Observation: ``Box(2)``, the position ``(x, y)`` in cells. Action:
    ``Box(2)`` in ``[-1, 1]``. Reward 0 (the task comes from the spec).
    ``reset(options={"position": (x, y)})`` starts at a given free point,
    ``options={"random_start": True}`` at a uniformly random point of a free
    reachable cell.
    """

    def __init__(
        self,
        layout: str = "iron_sword",
        render_mode: str | None = None,
        speed: float = 0.25,
        radius: float = 0.4,
    ) -> None:
        if not 0 < radius < 0.5:
            raise ValueError(f"radius={radius} must be in (0, 0.5) so that objects do not overlap")
        if not 0 < speed < 1:
            raise ValueError(f"speed={speed} must be in (0, 1) cells per step")
        self.layout: Layout = parse_layout(layout)
        self.task = self.layout.task
        self.props = self.layout.props
        self.speed, self.radius = float(speed), float(radius)
        w, h = self.layout.width, self.layout.height
        self.observation_space = spaces.Box(
            np.zeros(2, np.float32), np.array([w, h], np.float32), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # Object centres per proposition, as (x, y) arrays.
        self.objects: dict[str, np.ndarray] = {
            p: np.array([(c + 0.5, r + 0.5) for (r, c), q in self.layout.cell_props.items()
                         if q == p], dtype=np.float64).reshape(-1, 2)
            for p in self.props
        }
        self._centres = [(x, y, p) for p, xy in self.objects.items() for x, y in xy.tolist()]
        self._free_cells = grid_model(self.layout).valid_states
        self._cell_distances: Mapping[str, np.ndarray] | None = None
        r0, c0 = self.layout.start
        self.start = np.array([c0 + 0.5, r0 + 0.5])
        self.pos = self.start.copy()
        self._check_render_mode(render_mode)
        self._background: np.ndarray | None = None

    # -- dynamics ---------------------------------------------------------

    def _blocked(self, x: float, y: float) -> bool:
        return self.layout.blocked(math.floor(y), math.floor(x))

    def _move(self, pos: np.ndarray, delta: tuple[float, float]) -> np.ndarray:
        """Move one axis at a time, stopping at the edge of a blocked cell."""
        x, y = float(pos[0]), float(pos[1])
        nx = x + float(delta[0])
        if self._blocked(nx, y):
            nx = math.floor(x) + 1 - 1e-6 if delta[0] > 0 else float(math.floor(x))
        ny = y + float(delta[1])
        if self._blocked(nx, ny):
            ny = math.floor(y) + 1 - 1e-6 if delta[1] > 0 else float(math.floor(y))
        return np.array([nx, ny])

    def labels(self) -> frozenset[str]:
        x, y = float(self.pos[0]), float(self.pos[1])
        return frozenset(p for cx, cy, p in self._centres
                         if math.hypot(cx - x, cy - y) <= self.radius)

    def distance(self, prop: str) -> float:
        """Euclidean distance to the nearest disc where ``prop`` holds (0 inside)."""
        self._check_prop(prop)
        x, y = float(self.pos[0]), float(self.pos[1])
        d = min((math.hypot(cx - x, cy - y) for cx, cy, p in self._centres if p == prop),
                default=math.inf)
        return max(0.0, d - self.radius)

    def obs_positions(self, obs: np.ndarray) -> np.ndarray:
        """The positions ``(B, 2)`` in cells of a batch of observations ``(B, ...)``."""
        return np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)[:, :2]

    def obs_distances(self, obs: np.ndarray, kind: str = "graph") -> dict[str, np.ndarray]:
        """For a batch of observations, the distance in env steps at full speed to the
        nearest place where each proposition holds, read off the observations (for rewards
        of replayed transitions: the neural route's potential).

        ``graph``: the shortest path on the layout's grid, around obstacles, from the
        cell of the position to a cell of the proposition; ``euclidean``: the straight
        line to the nearest disc (0 inside; :meth:`distance`), through obstacles;
        ``none``: 0.
        """
        xy = self.obs_positions(obs)
        out = {}
        if kind == "none":
            return {p: np.zeros(len(xy)) for p in self.objects}
        if kind == "graph":
            # Through the cell of the position or one of its eight neighbours: the straight
            # line to that cell's centre, then the grid's shortest path from there, to the
            # edge of the target disc. Continuous in the position (a cell-wise distance is
            # flat inside a cell, and TD3's actor then finds no slope to follow).
            w, h = self.layout.width, self.layout.height
            col = np.floor(xy[:, 0]).astype(np.int64)
            row = np.floor(xy[:, 1]).astype(np.int64)
            dc, dr = np.meshgrid([-1, 0, 1], [-1, 0, 1])
            cc = np.clip(col[:, None] + dc.ravel()[None], 0, w - 1)  # (B, 9)
            rr = np.clip(row[:, None] + dr.ravel()[None], 0, h - 1)
            line = np.hypot(xy[:, 0, None] - (cc + 0.5), xy[:, 1, None] - (rr + 0.5))
            for p, d in self._grid_distances().items():
                via = (d[rr * w + cc] + line).min(axis=1)
                out[p] = np.maximum(via - self.radius, 0.0) / self.speed
            return out
        if kind != "euclidean":
            raise RlafError(f"unknown distance {kind!r} for {type(self).__name__}; choose "
                            "graph, euclidean or none")
        for p, centres in self.objects.items():
            if not len(centres):
                out[p] = np.full(len(xy), np.inf)
                continue
            d = np.hypot(xy[:, None, 0] - centres[None, :, 0],
                         xy[:, None, 1] - centres[None, :, 1]).min(axis=1)
            out[p] = np.maximum(d - self.radius, 0.0) / self.speed
        return out

    def _grid_distances(self) -> Mapping[str, np.ndarray]:
        """Shortest paths in cell moves on the layout's grid, per proposition and cell."""
        if self._cell_distances is None:
            self._cell_distances = grid_model(self.layout).distances
        return self._cell_distances

    def subgoal_gap(self, kind: str = "graph", statistic: str = "mean") -> float:
        """The typical distance between subgoals, in env steps at full speed: from each
        place where one proposition holds to the nearest place of another (``kind`` as in
        :meth:`obs_distances`), averaged over the places and the ordered pairs of
        propositions, or with ``statistic="max"`` the longest of them (at least one step)."""
        if statistic not in ("mean", "max"):
            raise ValueError(f"statistic={statistic!r} must be 'mean' or 'max'")
        means, longest = [], 1.0
        for p, a in self.objects.items():
            if not len(a):
                continue
            d = self.obs_distances(self._centre_obs(a), kind)
            for p2 in self.objects:
                if p2 != p and np.isfinite(d[p2]).all():
                    means.append(float(d[p2].mean()))
                    longest = max(longest, float(d[p2].max()))
        if statistic == "max":
            return longest
        return max(1.0, float(np.mean(means))) if means else 1.0

    def _centre_obs(self, xy: np.ndarray) -> np.ndarray:
        """Observations whose positions are ``xy`` (for :meth:`obs_distances`)."""
        return np.asarray(xy, dtype=np.float64)

    def _obs(self) -> np.ndarray:
        return self.pos.astype(np.float32)

    def _info(self) -> dict[str, Any]:
        return {"labels": self.labels()}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        if "position" in options:
            x, y = (float(v) for v in options["position"])
            if self._blocked(x, y):
                raise ValueError(f"options['position']=({x}, {y}) is not a free point")
            self.pos = np.array([x, y])
        elif options.get("random_start"):
            r, c = divmod(int(self.np_random.choice(self._free_cells)), self.layout.width)
            self.pos = np.array([c, r]) + self.np_random.uniform(0.0, 1.0, size=2) * 0.999
        else:
            self.pos = self.start.copy()
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ax, ay = np.asarray(action, dtype=np.float64).reshape(2).tolist()
        self.pos = self._move(self.pos, (min(max(ax, -1.0), 1.0) * self.speed,
                                         min(max(ay, -1.0), 1.0) * self.speed))
        return self._obs(), 0.0, False, False, self._info()

    # -- rendering --------------------------------------------------------

    def render_text(self) -> str:
        """The layout as text, ``A`` in the agent's cell, then its position."""
        cell = (math.floor(self.pos[1]), math.floor(self.pos[0]))
        return (draw_text(self.layout, cell)
                + f"position ({self.pos[0]:.2f}, {self.pos[1]:.2f})\n")

    def render_rgb(self, cell: int = 24) -> np.ndarray:
        """An RGB picture: obstacles, object discs, the agent as a black dot."""
        if self._background is None or self._background.shape[0] != self.layout.height * cell:
            self._background = draw_layout(self.layout, cell, prop_radius=self.radius)
        img = self._background.copy()
        draw_disc(img, self.pos[0] * cell, self.pos[1] * cell, cell * 0.15, (0, 0, 0))
        return img
