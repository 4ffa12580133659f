"""The guard tables' hub size (``rlaf_spec.dfa._HUB``), set for a block by the tests that
make their guards go through dominators that lead to fewer targets than by default."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from rlaf_spec import dfa as dfa_module


@contextmanager
def hub_size(n: int) -> Iterator[None]:
    """Build guards on every dominator leading to at least ``n`` targets, in the block."""
    saved = dfa_module._HUB
    dfa_module._HUB = n
    try:
        yield
    finally:
        dfa_module._HUB = saved
