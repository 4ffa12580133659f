"""The grid worlds: one class for the four tasks and their students.

A state is a cell index ``row * width + col``; actions are the four moves
``0`` left, ``1`` down, ``2`` right, ``3`` up (FrozenLake's order). A move into
an obstacle or off the grid leaves the agent where it is. A proposition holds
on the cells of its letter in the layout (:mod:`rlaf_learn.envs.layouts`);
the DFA, not the grid, decides which of those visits count, so e.g. the chest
before the key and a second piece of wood before the factory are simply
ignored events (see ``docs/environments.md``).
"""

from __future__ import annotations

import numpy as np

from rlaf_learn.envs.base import TabularEnv, TabularModel
from rlaf_learn.envs.layouts import Layout, draw_disc, draw_layout, draw_text, parse_layout

__all__ = ["GridWorld", "MOVES", "grid_model"]

#: (d_row, d_col) of actions 0..3: left, down, right, up.
MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))
_ARROWS = "<v>^"


def grid_model(layout: Layout) -> TabularModel:
    """The tabular model of a layout: moves blocked by obstacles, labels by cell."""
    h, w = layout.height, layout.width
    n = h * w
    trans = np.empty((n, len(MOVES)), dtype=np.int64)
    labels: list[frozenset[str]] = []
    feats = np.empty((n, 2), dtype=np.float32)
    for r in range(h):
        for c in range(w):
            s = r * w + c
            for a, (dr, dc) in enumerate(MOVES):
                r2, c2 = r + dr, c + dc
                trans[s, a] = s if layout.blocked(r2, c2) or layout.blocked(r, c) else r2 * w + c2
            prop = layout.cell_props.get((r, c))
            labels.append(frozenset({prop}) if prop else frozenset())
            feats[s] = (r / max(h - 1, 1), c / max(w - 1, 1))
    start = layout.start[0] * w + layout.start[1]
    cells = np.array([divmod(s, w) for s in range(n)], dtype=np.float64)
    return TabularModel.build(layout.props, trans, labels, start, feats, positions=cells)


class GridWorld(TabularEnv):
    """A fixed-layout grid world; ``layout`` names one of ``LAYOUTS``.

    With ``task`` (a key of ``LEGENDS``), ``layout`` is ASCII text instead, for
    custom maps: ``GridWorld("w.@.t", task="iron_sword")``.

    >>> env = GridWorld("iron_sword")
    >>> s, info = env.reset(seed=0)
    >>> env.distance("wood"), sorted(info["labels"])
    (3.0, [])
    """

    def __init__(self, layout: str = "iron_sword", render_mode: str | None = None,
                 task: str | None = None) -> None:
        self.layout = parse_layout(layout, task)
        self.task = self.layout.task
        self.props = self.layout.props
        self._init_spaces(grid_model(self.layout))
        self._check_render_mode(render_mode)
        self._background: np.ndarray | None = None

    def cell(self, s: int | None = None) -> tuple[int, int]:
        """``(row, col)`` of state ``s`` (default: the current state)."""
        return divmod(self.state if s is None else int(s), self.layout.width)

    def render_text(self) -> str:
        """The layout as text with the agent as ``A``."""
        return draw_text(self.layout, self.cell())

    def render_rgb(self, cell: int = 24) -> np.ndarray:
        """An RGB picture of the layout with the agent as a black disc."""
        if self._background is None or self._background.shape[0] != self.layout.height * cell:
            self._background = draw_layout(self.layout, cell)
        img = self._background.copy()
        r, c = self.cell()
        draw_disc(img, (c + 0.5) * cell, (r + 0.5) * cell, cell * 0.3, (0, 0, 0))
        return img
