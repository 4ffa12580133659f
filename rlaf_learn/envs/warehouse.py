"""Warehouse robotics: a battery-powered robot fetches a scanner, scans, returns it, delivers.

The floor is the 6 x 8 ``warehouse`` layout (shelves ``#``; ``s`` the scanner
station, ``z`` the zone to scan, ``i`` the item, ``d`` the dock), with the
continuous point dynamics of :class:`~rlaf_learn.envs.continuous.ContinuousGridWorld`.
The robot keeps a little state of its own, so that a policy without the DFA
can still see where it is in the job: whether it holds the scanner, its
battery, four task flags, and proximity bits. Labels stay positional (a
proposition holds near its object); the spec decides which visits count.

Observation ``Box(12)`` in ``[0, 1]``:

====  ==========================================================
0, 1  position ``x / 8``, ``y / 6``
2     scanner held
3     battery (drains with speed; recharged at the station; at 0 the robot
      cannot move, and the episode terminates: the job can no longer be done)
4-7   flags: scanner taken, zone scanned, scanner returned, item picked
8     progress: mean of the four flags
9     step count / ``max_steps``
10    near an obstacle or wall (within 0.3)
11    near an object (within 0.5 of a labelled disc)
====  ==========================================================
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from rlaf_learn.envs.continuous import ContinuousGridWorld

__all__ = ["WarehouseRobotics"]


class WarehouseRobotics(ContinuousGridWorld):
    """The warehouse task with a 12-D observation and a 2-D velocity action.

    An empty battery ends the episode (``terminated``): a robot that cannot move
    cannot reach the station to recharge, so nothing it does changes the state again
    but the step count. Before, such an episode went on to its step limit, and in
    training runs about half the replay buffer was the robot standing still
    (docs/results.md, "Tenth runs").

    The flags follow the job's own logic: the scanner is taken at the station
    when the robot holds nothing and has not scanned yet; holding it in the
    zone scans; back at the station after scanning it is returned; the item
    is picked up when the robot's hands are free after returning the scanner.

    ``reset(options={"subgoals_done": k})`` starts with the first ``k`` steps of
    the job done (1: the scanner held, 2: and the zone scanned, 3: the scanner
    returned, 4 or more: the item picked), so that a coverage start in a later DFA state
    of the shipped spec sees the flags a robot that got there would have.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        speed: float = 0.25,
        radius: float = 0.4,
        max_steps: int = 500,
        drain: float = 0.004,
    ) -> None:
        super().__init__("warehouse", render_mode=render_mode, speed=speed, radius=radius)
        self.max_steps = int(max_steps)
        self.drain = float(drain)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(12,), dtype=np.float32)
        self._reset_job()

    def _reset_job(self, done: int = 0) -> None:
        if done < 0:
            raise ValueError(f"options['subgoals_done']={done} is negative")
        self.held = done in (1, 2)  # taken, not yet returned
        self.battery = 1.0
        self.flags = np.arange(4) < done  # taken, scanned, returned, item
        self.t = 0

    def _near_wall(self, margin: float = 0.3) -> bool:
        x, y = self.pos
        return any(self._blocked(x + dx, y + dy)
                   for dx, dy in ((margin, 0), (-margin, 0), (0, margin), (0, -margin)))

    def obs_positions(self, obs: np.ndarray) -> np.ndarray:
        """Positions in cells: the first two features, scaled back."""
        o = np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)
        return o[:, :2] * np.array([self.layout.width, self.layout.height])

    def _centre_obs(self, xy: np.ndarray) -> np.ndarray:
        return np.asarray(xy, dtype=np.float64) / np.array([self.layout.width,
                                                            self.layout.height])

    def _obs(self) -> np.ndarray:
        x, y = float(self.pos[0]), float(self.pos[1])
        near_object = min(math.hypot(cx - x, cy - y) for cx, cy, _ in self._centres) \
            <= self.radius + 0.5
        return np.array([
            self.pos[0] / self.layout.width, self.pos[1] / self.layout.height,
            float(self.held), self.battery, *self.flags.astype(float), self.flags.mean(),
            min(self.t / self.max_steps, 1.0), float(self._near_wall()), float(near_object),
        ], dtype=np.float32).clip(0.0, 1.0)

    def _info(self) -> dict[str, Any]:
        return {"labels": self.labels(), "battery": self.battery, "held": self.held}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self._reset_job(int((options or {}).get("subgoals_done", 0)))
        return super().reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ax, ay = (min(max(v, -1.0), 1.0)
                  for v in np.asarray(action, dtype=np.float64).reshape(2).tolist())
        if self.battery > 0:
            self.pos = self._move(self.pos, (ax * self.speed, ay * self.speed))
            self.battery = max(0.0, self.battery - self.drain * (0.25 + math.hypot(ax, ay)))
        self.t += 1
        labels = self.labels()
        taken, scanned, returned, _ = self.flags
        if "station" in labels:
            self.battery = 1.0
            if not self.held and not taken:
                self.held = self.flags[0] = True
            elif self.held and scanned:
                self.held, self.flags[2] = False, True
        elif "zone" in labels and self.held:
            self.flags[1] = True
        elif "item" in labels and returned and not self.held:
            self.flags[3] = True
        return self._obs(), 0.0, self.battery <= 0.0, False, self._info()

    def render_text(self) -> str:
        flags = "".join(ch if f else "-" for ch, f in zip("TSRI", self.flags, strict=True))
        return (super().render_text()
                + f"battery {self.battery:.2f} held {int(self.held)} flags {flags}"
                + f" step {self.t}\n")
