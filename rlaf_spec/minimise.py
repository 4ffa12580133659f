"""Minimisation: merge states with equal residual languages, number canonically.

Moore's partition refinement on symbolic transitions: a state's signature is
its block and its decision diagram with every leaf replaced by the leaf's
block.  Diagrams are hash-consed and states share nodes, so a round is one
pass over the node table in table order (children first), whatever the
alphabet size and without recursion.

The result is numbered breadth-first from the initial state (successors in
diagram order, low branch first), and its node table is built in that order
too, so equal languages give identical automata: the same ``nodes``,
``roots`` and ``accepting``.

>>> from rlaf_spec.diagram import DiagramBuilder, leaf
>>> b = DiagramBuilder()
>>> # Three states over one proposition; states 1 and 2 both accept forever.
>>> roots = [b.node(0, leaf(0), leaf(1)), leaf(2), leaf(1)]
>>> minimise(b.nodes(), roots, frozenset({1, 2}))
(((0, -2, -3),), (0, -3), frozenset({1}))
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from rlaf_spec.diagram import INVALID, DiagramBuilder, Node, leaves_in_order

__all__ = ["minimise", "Minimal"]

Minimal = tuple[tuple[Node, ...], tuple[int, ...], frozenset[int]]


def minimise(nodes: Sequence[Node], roots: Sequence[int], accepting: frozenset[int],
             initial: int = 0, *, canonical: bool = False) -> Minimal:
    """The minimal automaton of ``roots`` over ``nodes``: ``(nodes, roots, accepting)``.

    Only the states reachable from ``initial`` are kept; the result's initial
    state is 0.  ``nodes`` must list children before parents (as a
    :class:`~rlaf_spec.diagram.DiagramBuilder` does).  ``canonical`` says
    that the input is already numbered the way the result is (every state
    reachable, breadth-first from ``initial`` = 0, the table built post-order,
    low branch first, as the compiler builds it): if no two states merge, the
    input is then returned as it is, without renumbering or rebuilding.
    """
    n = len(roots)
    if canonical:
        if initial != 0:
            raise ValueError("a canonical input starts in state 0")
        order = list(range(n))
    else:
        order = _reachable(nodes, roots, initial)
    unreachable = n + 1  # a block of its own for leaves nobody reaches
    block = [unreachable] * n
    for q in order:
        block[q] = 1 if q in accepting else 0
    count = len({block[q] for q in order})
    with_distances = False
    while True:
        sig_of = _relabel_all(nodes, block)
        signatures: dict[tuple[int, int], int] = {}
        new = [unreachable] * n
        for q in order:
            r = roots[q]
            key = (block[q], sig_of[r] if r >= 0 else _leaf(r, block))
            new[q] = signatures.setdefault(key, len(signatures))
        block = new
        if len(signatures) == len(order):
            break  # every state its own block: nothing left to split
        if not with_distances:
            # Split by distance to acceptance, which equivalent states share:
            # a long chain is then split at once instead of in one round per
            # state (Moore's rounds follow the longest distinguishing word).
            # Only computed when one round did not already separate every state.
            with_distances = True
            dist = _distances(nodes, roots, accepting)
            classes: dict[tuple[int, float], int] = {}
            for q in order:
                block[q] = classes.setdefault((block[q], dist[q]), len(classes))
            count = len(classes)
            continue
        if len(signatures) == count:
            break
        count = len(signatures)
    if canonical and len(signatures) == n:
        # The input's numbering and table are already the canonical ones.
        return tuple(nodes), tuple(roots), frozenset(accepting)
    # Canonical numbering: breadth-first over blocks from the initial block.
    rep: dict[int, int] = {}
    for q in order:
        rep.setdefault(block[q], q)
    number = {block[initial]: 0}
    queue = [block[initial]]
    seen: set[int] = set()
    i = 0
    while i < len(queue):
        for q in leaves_in_order(nodes, [roots[rep[queue[i]]]], seen):
            b = block[q]
            if b not in number:
                number[b] = len(queue)
                queue.append(b)
        i += 1
    mapping = [number.get(b, 0) for b in block]
    final = DiagramBuilder()
    memo: dict[int, int] = {}
    new_roots = tuple(_rebuild(nodes, roots[rep[b]], mapping, final, memo) for b in queue)
    new_accepting = frozenset(number[block[q]] for q in order if q in accepting)
    return final.nodes(), new_roots, new_accepting


def _reachable(nodes: Sequence[Node], roots: Sequence[int], initial: int) -> list[int]:
    """The states reachable from ``initial``, breadth-first (shared nodes walked once)."""
    order = [initial]
    found = {initial}
    seen: set[int] = set()
    i = 0
    while i < len(order):
        for q in leaves_in_order(nodes, [roots[order[i]]], seen):
            if q not in found:
                found.add(q)
                order.append(q)
        i += 1
    return order


def _distances(nodes: Sequence[Node], roots: Sequence[int],
               accepting: frozenset[int]) -> list[float]:
    """Fewest letters from each state to an accepting one (``inf`` if none).

    A 0-1 breadth-first search backwards over states and shared diagram
    nodes: a state reaches its root in one letter, a node its children in
    none, so the work is linear in the table, not in the edges.
    """
    n = len(roots)
    # Items: states 0..n-1, then node u as n + u.
    preds: list[list[int]] = [[] for _ in range(n + len(nodes))]  # weight-0 predecessors

    def item(ref: int) -> int:
        return n + ref if ref >= 0 else -ref - 2

    for u, (_, lo, hi) in enumerate(nodes):
        for child in (lo, hi):
            if child != INVALID:
                preds[item(child)].append(n + u)
    root_of: list[list[int]] = [[] for _ in range(n + len(nodes))]  # weight-1 predecessors
    for q, r in enumerate(roots):
        if r != INVALID:
            root_of[item(r)].append(q)
    inf = float("inf")
    dist = [inf] * (n + len(nodes))
    front: deque[int] = deque()
    for q in accepting:
        if 0 <= q < n:
            dist[q] = 0
            front.append(q)
    while front:
        x = front.popleft()
        d = dist[x]
        for y in preds[x]:
            if d < dist[y]:
                dist[y] = d
                front.appendleft(y)
        for q in root_of[x]:
            if d + 1 < dist[q]:
                dist[q] = d + 1
                front.append(q)
    return dist[:n]


def _leaf(ref: int, block: Sequence[int]) -> int:
    return ref if ref == INVALID else -block[-ref - 2] - 2


def _relabel_all(nodes: Sequence[Node], block: Sequence[int]) -> list[int]:
    """Every node with leaf q replaced by leaf ``block[q]``, in one pass (children first)."""
    builder = DiagramBuilder()
    make = builder.node
    out = [0] * len(nodes)
    for u, (var, lo, hi) in enumerate(nodes):
        a = out[lo] if lo >= 0 else (lo if lo == INVALID else -block[-lo - 2] - 2)
        b = out[hi] if hi >= 0 else (hi if hi == INVALID else -block[-hi - 2] - 2)
        out[u] = make(var, a, b)
    return out


def _rebuild(nodes: Sequence[Node], root: int, mapping: Sequence[int],
             builder: DiagramBuilder, memo: dict[int, int]) -> int:
    """``root`` with each leaf q replaced by ``mapping[q]``, built post-order, low first."""
    def ref(u: int) -> int:
        if u >= 0:
            return memo[u]
        return u if u == INVALID else -mapping[-u - 2] - 2

    if root < 0:
        return ref(root)
    stack = [root]
    while stack:
        u = stack[-1]
        if u in memo:
            stack.pop()
            continue
        var, lo, hi = nodes[u]
        if lo >= 0 and lo not in memo:
            stack.append(lo)
            continue
        if hi >= 0 and hi not in memo:
            stack.append(hi)
            continue
        stack.pop()
        memo[u] = builder.node(var, ref(lo), ref(hi))
    return memo[root]
