"""Multi-terminal decision diagrams: a DFA's transitions, one shared table.

A state's transition function is a decision diagram over the propositions
(by index in the DFA's ``props``) whose leaves are successor states.  All
states share one table of hash-consed nodes, so equal sub-functions are one
node, and a node's children always come before it in the table: one pass in
table order visits children before parents, with no recursion.

A reference ``r >= 0`` is a node ``(var, lo, hi)``: ``lo`` if the
proposition is false, ``hi`` if true.  ``r < 0`` is a leaf: ``INVALID``
(-1) for letters outside the alphabet (two exclusive propositions at once),
else ``leaf(q)`` for state ``q``.

>>> b = DiagramBuilder()
>>> r = b.node(0, leaf(0), leaf(1))
>>> b.node(0, leaf(0), leaf(1)) == r, b.node(1, r, r) == r
(True, True)
>>> leaves_in_order(b.nodes(), [r])
[0, 1]
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["INVALID", "Node", "DiagramBuilder", "leaf", "leaf_state", "leaves_in_order",
           "leaf_sets"]

#: Diagram leaf for letters outside the alphabet (two exclusive props at once).
INVALID = -1
Node = tuple[int, int, int]  # (prop index, lo, hi); refs < 0 are leaves


def leaf(q: int) -> int:
    """The diagram reference of the leaf "go to state q"."""
    return -q - 2


def leaf_state(ref: int) -> int:
    """The state of a leaf reference (inverse of :func:`leaf`)."""
    return -ref - 2


class DiagramBuilder:
    """Hash-consed decision-diagram nodes; equal functions share one reference."""

    INVALID = INVALID

    def __init__(self) -> None:
        self._nodes: list[Node] = []
        self._unique: dict[Node, int] = {}

    leaf = staticmethod(leaf)

    def node(self, var: int, lo: int, hi: int) -> int:
        """The node reading ``var``, reduced (``lo == hi`` is just ``lo``) and shared."""
        if lo == hi:
            return lo
        key = (var, lo, hi)
        ref = self._unique.get(key)
        if ref is None:
            ref = len(self._nodes)
            self._nodes.append(key)
            self._unique[key] = ref
        return ref

    def fresh(self, var: int, lo: int, hi: int) -> int:
        """Append a node the caller knows to be new and reduced (no look-up, not shared).

        For a caller that translates an already reduced, shared diagram one
        to one: its nodes are distinct functions, so no two translations meet.
        """
        self._nodes.append((var, lo, hi))
        return len(self._nodes) - 1

    def __len__(self) -> int:
        return len(self._nodes)

    def nodes(self) -> tuple[Node, ...]:
        return tuple(self._nodes)


def leaves_in_order(nodes: Sequence[Node], roots: Sequence[int],
                    seen: set[int] | None = None) -> list[int]:
    """Leaf states under ``roots``, depth-first, low branch first, each once.

    ``seen`` (nodes and leaves already visited) may be shared between calls,
    so that walking many states that share nodes costs the table once.
    """
    seen = set() if seen is None else seen
    out: list[int] = []
    stack = list(reversed(roots))
    while stack:
        u = stack.pop()
        if u in seen:
            continue
        seen.add(u)
        if u < 0:
            if u != INVALID:
                out.append(leaf_state(u))
        else:
            _, lo, hi = nodes[u]
            stack.append(hi)
            stack.append(lo)
    return out


def leaf_sets(nodes: Sequence[Node], roots: Sequence[int]) -> list[list[int]]:
    """For each root, the states its diagram reaches, in depth-first order (low first)."""
    return [leaves_in_order(nodes, [r]) for r in roots]
