"""Shared pytest configuration and fixtures.

The tabular products are built once per session: building one runs the DFA
analysis and the env model, and no test writes into a product's arrays (a
test that needs another product builds its own ``TabularProduct(model, dfa)``).
"""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from rlaf_learn.envs.layouts import Layout
    from rlaf_learn.tasks.product import TabularProduct

# The reference worker runs inside the ltlf2dfa venv (it imports ltlf2dfa and
# the old `lark-parser`); it is not importable here, so doctest collection
# must not import it.
collect_ignore = ["reference/ltlf2dfa_worker.py"]

IRON_SWORD = "rlaf/IronSword-v0"


@cache
def _product(env_id: str) -> TabularProduct:
    # Imported here, not at the top: the spec tests (rlaf_spec only) should not pay
    # for gymnasium and the env models at collection.
    from rlaf_learn.tasks.product import TabularProduct

    return TabularProduct.from_env(env_id)


@pytest.fixture(scope="session")
def tabular() -> Callable[[str], TabularProduct]:
    """``tabular(env_id)``: the env's :class:`TabularProduct` with its default spec, built
    once per session."""
    return _product


@pytest.fixture(scope="session")
def iron() -> TabularProduct:
    """Iron Sword's product with its default spec (the smallest full task)."""
    return _product(IRON_SWORD)


def _layout_bfs(layout: Layout, prop: str) -> dict[tuple[int, int], int]:
    """Grid distance from each reachable cell to the nearest cell labelled ``prop``: a
    breadth-first search over the layout's text, moving in four directions around its
    obstacles, written here so that it shares nothing with the env models it checks."""
    dist = {rc: 0 for rc, q in layout.cell_props.items() if q == prop}
    frontier = list(dist)
    while frontier:
        nxt = []
        for r, c in frontier:
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                rc = (r + dr, c + dc)
                if not layout.blocked(*rc) and rc not in dist:
                    dist[rc] = dist[(r, c)] + 1
                    nxt.append(rc)
        frontier = nxt
    return dist


@pytest.fixture(scope="session")
def layout_bfs() -> Callable[[Layout, str], dict[tuple[int, int], int]]:
    """``layout_bfs(layout, prop)``: ``{(row, col): distance}`` to the nearest ``prop`` cell,
    by an independent breadth-first search on the layout (unreachable cells left out)."""
    return _layout_bfs


@pytest.fixture
def user_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                ) -> Callable[[dict[str, str]], Path]:
    """``write({name: text})``: a user's files (env modules, specs) in an empty folder that
    is the working directory and on ``sys.path``, as docs/your-environment.md sets one up;
    a module of the same name imported by an earlier test is forgotten."""

    def write(files: dict[str, str]) -> Path:
        for name, text in files.items():
            (tmp_path / name).write_text(textwrap.dedent(text))
            if name.endswith(".py"):
                monkeypatch.delitem(sys.modules, name[:-3], raising=False)
        monkeypatch.chdir(tmp_path)
        monkeypatch.syspath_prepend(str(tmp_path))
        return tmp_path

    return write
