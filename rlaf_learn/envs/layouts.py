"""The fixed ASCII layouts of the four grid tasks and their students.

Legend, shared by all layouts: ``.`` free, ``@`` start (free), ``#`` rock,
``~`` river, ``^`` tree (all three block), and one lower-case letter per
proposition, given per task in :data:`LEGENDS`. The warehouse floor of
:mod:`rlaf_learn.envs.warehouse` is written the same way. Rows are listed top to
bottom; cell ``(row, col)`` has index ``row * width + col``. The continuous
versions (:mod:`rlaf_learn.envs.continuous`) reuse the small layouts, one unit
square per cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "LAYOUTS", "LEGENDS", "OBSTACLES", "PROP_COLOURS", "Layout", "draw_disc", "draw_layout",
    "draw_text", "parse_layout",
]

#: Characters that block movement.
OBSTACLES = frozenset("#~^")

#: Letter -> proposition, per task.
LEGENDS: dict[str, dict[str, str]] = {
    "iron_sword": {"w": "wood", "t": "table", "s": "stone", "i": "iron"},
    "dungeon_quest": {"k": "key", "c": "chest", "s": "shield", "d": "dragon"},
    "blind_craftsman": {"w": "wood", "f": "factory", "h": "home"},
    "building_bridge": {"w": "wood", "i": "iron", "f": "factory"},
    "warehouse_robotics": {"s": "station", "z": "zone", "i": "item", "d": "dock"},
}

#: (task, ASCII) per layout name.
LAYOUTS: dict[str, tuple[str, str]] = {
    "iron_sword": ("iron_sword", """
w.#.s
..#..
.@t..
##...
i...#
"""),
    "iron_sword_student": ("iron_sword", """
i...#....s
.##.#.##..
..#...#...
#.#.###.##
..#.......
.##.#####.
....#..t#.
.####.##..
..@#.....#
w..#.###..
"""),
    "dungeon_quest": ("dungeon_quest", """
k..#..s
.#.#.#.
.#...#.
.#.@.#.
.####..
.......
c#...#d
"""),
    "dungeon_quest_student": ("dungeon_quest", """
s......#......c
.#####.#.#####.
.#...#.#.#...#.
.#.#.#...#.#.#.
.#.#.#####.#.#.
...#.......#...
####.#####.####
.....#.@.#.....
.###.#...#.###.
.#...##.##...#.
.#.#.......#.#.
.#.#########.#.
.#...........#.
.#####.#.#####.
k......#......d
"""),
    "blind_craftsman": ("blind_craftsman", """
w...#h
.##.#.
.#..#.
.#.@..
.####.
.....f
"""),
    "blind_craftsman_student": ("blind_craftsman", """
f....#.....h
.###.#.###..
.#...#...#..
.#.#####.#.#
.#.......#..
.####.####.#
......@.....
#.###.####.#
..#.....#...
.##.###.#.##
....#.....#.
##.##.###..w
"""),
    "building_bridge": ("building_bridge", """
w.^^~..i
..^.~.#.
....~...
.^..~~.#
#.@.....
..#.#.~.
^.....~f
^^.#..~.
"""),
    "building_bridge_student": ("building_bridge", """
f...^^..#....~~.....
.##.^^..#.##.~~.###.
.#......#..#.~~...#.
.#.####.##.#.~~.#.#.
.#....#....#.~~.#...
.####.#.####.~~.###.
......#......~~.....
^^^.#####.#..~~.#.##
....#...#.#..~~.#...
.##.#.#.#.##....#.#.
.#..#.#......~~...#.
.#.##.####.#.~~.###.
.#.@..#....#.~~.....
.####.#.####.~~.##.#
......#......~~..#..
.###.###.###.~~#.#.#
...#...#...#.~~#....
.#.###.#.#.#.~~####.
.#i....#.#.#.~~.....
.#######.#...~~.##.w
"""),
    "warehouse": ("warehouse_robotics", """
..#..#.d
..#..#..
s...##..
.@......
..##..#.
z..#..#i
"""),
}

#: RGB colour of each proposition's cells (and objects) in pictures.
PROP_COLOURS: dict[str, tuple[int, int, int]] = {
    "wood": (150, 95, 40), "table": (230, 160, 40), "stone": (140, 140, 150),
    "iron": (90, 120, 200), "key": (240, 210, 30), "chest": (170, 110, 60),
    "shield": (60, 170, 220), "dragon": (210, 40, 40), "factory": (200, 90, 200),
    "home": (60, 180, 80), "station": (230, 160, 40), "zone": (60, 170, 220),
    "item": (200, 90, 200), "dock": (60, 180, 80),
}
_TERRAIN: dict[str, tuple[int, int, int]] = {
    ".": (245, 245, 240), "@": (245, 245, 240), "#": (70, 70, 70),
    "~": (70, 130, 220), "^": (30, 110, 50),
}


@dataclass(frozen=True)
class Layout:
    """A parsed layout: its rows, start cell, and proposition of each labelled cell."""

    name: str
    task: str
    rows: tuple[str, ...]
    start: tuple[int, int]
    cell_props: dict[tuple[int, int], str]

    @property
    def height(self) -> int:
        return len(self.rows)

    @property
    def width(self) -> int:
        return len(self.rows[0])

    def blocked(self, r: int, c: int) -> bool:
        """True outside the grid and on obstacles."""
        inside = 0 <= r < self.height and 0 <= c < self.width
        return not inside or self.rows[r][c] in OBSTACLES

    @property
    def props(self) -> tuple[str, ...]:
        """The task's propositions, in legend order."""
        return tuple(LEGENDS[self.task].values())


def parse_layout(name: str, task: str | None = None) -> Layout:
    """Parse ``LAYOUTS[name]``, or ``name`` itself as ASCII when ``task`` names a legend.

    Rows must have equal width and there must be one ``@``.

    >>> parse_layout("w.@.t", task="iron_sword").cell_props
    {(0, 0): 'wood', (0, 4): 'table'}
    """
    if task is None:
        if name not in LAYOUTS:
            raise KeyError(f"unknown layout {name!r}; known: {', '.join(LAYOUTS)} "
                           "(or pass ASCII text with task=...)")
        task, text = LAYOUTS[name]
    else:
        if task not in LEGENDS:
            raise KeyError(f"unknown task {task!r}; known: {', '.join(LEGENDS)}")
        text, name = name, "custom"
    rows = tuple(line for line in text.strip("\n").splitlines())
    legend = LEGENDS[task]
    if len({len(r) for r in rows}) != 1:
        raise ValueError(f"layout {name!r}: rows differ in width")
    start: tuple[int, int] | None = None
    cell_props: dict[tuple[int, int], str] = {}
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            if ch == "@":
                start = (r, c)
            elif ch in legend:
                cell_props[(r, c)] = legend[ch]
            elif ch not in _TERRAIN:
                raise ValueError(f"layout {name!r}: unknown character {ch!r} at ({r}, {c})")
    if start is None:
        raise ValueError(f"layout {name!r} has no start '@'")
    return Layout(name, task, rows, start, cell_props)


def draw_layout(layout: Layout, cell: int = 24, prop_radius: float | None = None) -> np.ndarray:
    """An RGB picture (uint8, H*cell x W*cell x 3) of the layout without the agent.

    Labelled cells are filled with their proposition's colour, or, with
    ``prop_radius`` (in cells), drawn as discs of that radius (the continuous
    versions).
    """
    img = np.zeros((layout.height * cell, layout.width * cell, 3), dtype=np.uint8)
    for r, row in enumerate(layout.rows):
        for c, ch in enumerate(row):
            prop = layout.cell_props.get((r, c))
            colour = PROP_COLOURS[prop] if prop and prop_radius is None else _TERRAIN.get(ch)
            img[r * cell:(r + 1) * cell, c * cell:(c + 1) * cell] = colour or _TERRAIN["."]
    img[::cell, :] = (200, 200, 200)  # grid lines
    img[:, ::cell] = (200, 200, 200)
    if prop_radius is not None:
        for (r, c), prop in layout.cell_props.items():
            draw_disc(img, (c + 0.5) * cell, (r + 0.5) * cell, prop_radius * cell,
                      PROP_COLOURS[prop])
    return img


def draw_text(layout: Layout, agent: tuple[int, int]) -> str:
    """The layout as text lines (newline-terminated), the start shown free, ``A`` at
    the agent's cell ``(row, col)``.

    >>> print(draw_text(parse_layout("w.@.t", task="iron_sword"), (0, 1)), end="")
    wA..t
    """
    r0, c0 = agent
    lines = []
    for r, row in enumerate(layout.rows):
        chars = ["." if ch == "@" else ch for ch in row]
        if r == r0:
            chars[c0] = "A"
        lines.append("".join(chars))
    return "\n".join(lines) + "\n"


def draw_disc(img: np.ndarray, cx: float, cy: float, radius: float,
              colour: tuple[int, int, int]) -> None:
    """Paint a filled disc centred at pixel ``(cx, cy)`` into ``img`` in place."""
    h, w = img.shape[:2]
    ys, xs = np.ogrid[:h, :w]
    img[(xs + 0.5 - cx) ** 2 + (ys + 0.5 - cy) ** 2 <= radius ** 2] = colour
