"""Mountain-car collection: a rover on a 1-D terrain collects three items, then goes home.

Twenty positions with integer heights and rocks, written as ASCII below. The
state is (position, energy 0..4, inventory of three bits); actions are ``0``
left, ``1`` right, ``2`` rest. A move costs the height it climbs plus
:data:`ROCK_COST` when it lands on a rock (positions 5, 10, 15); going
down or along is free. A move the rover cannot pay for fails (it stays, energy
unchanged). Resting gains one energy (up to 4). An item is put into the
inventory the first time the rover stands on it, in any order; the labels are
positional (``power_cell`` holds on the power cell's position, always), so it
is the spec that asks for power cell, sensor array, data crystal, then base
station in that order.

The environment is discrete and deterministic: ``Discrete(800)`` observation,
the state index ``(pos * 5 + energy) * 8 + inventory``, with the 9-D feature
vector of DESIGN 4 (position / 19, one-hot energy, three inventory bits) in
``info["features"]`` and ``model.features``.
"""

from __future__ import annotations

import numpy as np

from rlaf_learn.envs.base import TabularEnv, TabularModel

__all__ = ["MountainCarCollection", "TERRAIN", "ITEMS", "mountain_car_model"]

#: Height of each position (digits), and what lies there: ``p`` power cell,
#: ``s`` sensor array, ``c`` data crystal, ``b`` base station, ``#`` rock,
#: ``@`` start.
TERRAIN = "33321100122100112333"
ITEMS = "..p..#.c..#@.b.#..s."
LEGEND = {"p": "power_cell", "s": "sensor_array", "c": "data_crystal", "b": "base_station"}
#: Inventory bit of each collectable item.
INVENTORY = ("power_cell", "sensor_array", "data_crystal")
ROCK_COST = 2
MAX_ENERGY = 4
N_POS, N_ENERGY, N_INV = len(TERRAIN), MAX_ENERGY + 1, 2 ** len(INVENTORY)


def _index(pos: int, energy: int, inv: int) -> int:
    return (pos * N_ENERGY + energy) * N_INV + inv


def mountain_car_model() -> TabularModel:
    """The tabular model of the terrain: 800 states, 3 actions."""
    heights = [int(h) for h in TERRAIN]
    n = N_POS * N_ENERGY * N_INV
    trans = np.empty((n, 3), dtype=np.int64)
    labels: list[frozenset[str]] = []
    feats = np.zeros((n, 9), dtype=np.float32)
    for pos in range(N_POS):
        item = LEGEND.get(ITEMS[pos])
        for e in range(N_ENERGY):
            for inv in range(N_INV):
                s = _index(pos, e, inv)
                for a, d in ((0, -1), (1, 1)):
                    p2 = pos + d
                    cost = (max(0, heights[p2] - heights[pos]) + ROCK_COST * (ITEMS[p2] == "#")
                            if 0 <= p2 < N_POS else None)
                    if cost is None or cost > e:
                        trans[s, a] = s
                    else:
                        item2 = LEGEND.get(ITEMS[p2])
                        inv2 = inv | (1 << INVENTORY.index(item2) if item2 in INVENTORY else 0)
                        trans[s, a] = _index(p2, e - cost, inv2)
                trans[s, 2] = _index(pos, min(e + 1, MAX_ENERGY), inv)
                labels.append(frozenset({item}) if item else frozenset())
                feats[s, 0] = pos / (N_POS - 1)
                feats[s, 1 + e] = 1.0
                feats[s, 6:9] = [(inv >> k) & 1 for k in range(len(INVENTORY))]
    start = _index(ITEMS.index("@"), MAX_ENERGY, 0)
    # A state's position on the terrain (its energy and inventory are not places).
    where = np.array([s // (N_ENERGY * N_INV) for s in range(len(labels))], dtype=np.float64)
    return TabularModel.build(tuple(LEGEND.values()), trans, labels, start, feats,
                              positions=where[:, None])


class MountainCarCollection(TabularEnv):
    """The rover task as a discrete, deterministic gymnasium environment.

    >>> env = MountainCarCollection()
    >>> s, info = env.reset(seed=0)
    >>> env.position, env.energy, info["features"].shape
    (11, 4, (9,))
    """

    task = "mountain_car_collection"
    props = tuple(LEGEND.values())

    def __init__(self, render_mode: str | None = None) -> None:
        self._init_spaces(mountain_car_model())
        self._check_render_mode(render_mode)

    @property
    def position(self) -> int:
        return self.state // (N_ENERGY * N_INV)

    @property
    def energy(self) -> int:
        return (self.state // N_INV) % N_ENERGY

    @property
    def inventory(self) -> tuple[str, ...]:
        inv = self.state % N_INV
        return tuple(p for k, p in enumerate(INVENTORY) if inv >> k & 1)

    def render_text(self) -> str:
        """Terrain profile (``^`` per height unit), items, the rover ``A``, energy."""
        top = max(int(h) for h in TERRAIN)
        rows = ["".join("^" if int(h) >= level else " " for h in TERRAIN)
                for level in range(top, 0, -1)]
        rows.append(ITEMS.replace("@", "."))
        rows.append(" " * self.position + "A")
        inv = ", ".join(self.inventory) or "-"
        rows.append(f"energy {self.energy}/{MAX_ENERGY} inventory {inv}")
        return "\n".join(rows) + "\n"

    def render_rgb(self, cell: int = 24) -> np.ndarray:
        """Side view: terrain columns, rocks, coloured items, the rover, an energy bar."""
        colours = {"power_cell": (240, 210, 30), "sensor_array": (60, 170, 220),
                   "data_crystal": (200, 90, 200), "base_station": (60, 180, 80)}
        top = max(int(h) for h in TERRAIN) + 3
        img = np.full((top * cell, N_POS * cell, 3), 245, dtype=np.uint8)
        for x, (h, ch) in enumerate(zip(TERRAIN, ITEMS, strict=True)):
            ground = (top - int(h) - 1) * cell
            img[ground:, x * cell:(x + 1) * cell] = (150, 120, 80)
            box = img[ground - cell:ground, x * cell:(x + 1) * cell]
            if ch == "#":
                box[cell // 3:] = (70, 70, 70)
            elif ch in LEGEND:
                box[cell // 4:, cell // 4:3 * cell // 4] = colours[LEGEND[ch]]
        x = self.position
        ground = (top - int(TERRAIN[x]) - 1) * cell
        img[ground - cell // 2:ground, x * cell + 3:(x + 1) * cell - 3] = (0, 0, 0)
        img[: cell // 3, : self.energy * 2 * cell] = (220, 60, 60)
        img[:, ::cell] = (200, 200, 200)
        return img
