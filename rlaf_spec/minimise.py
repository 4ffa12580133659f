"""Minimisation: merge states with equal residual languages, number canonically.

Moore's partition refinement on symbolic transitions: a state's signature is
its block and its decision diagram with every leaf replaced by the leaf's
block.  Diagrams are hash-consed, so equal signatures are equal integers and
a round costs one pass over the diagram nodes, whatever the alphabet size.

The result is numbered breadth-first from the initial state (successors in
diagram order), so equal languages give identical DFAs.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from rlaf_spec.dfa import DFA, INVALID, DiagramBuilder, Node, leaf, leaf_state

__all__ = ["minimise"]


def _relabel(nodes: Sequence[Node], mapping: Mapping[int, int], builder: DiagramBuilder,
             memo: dict[int, int], u: int) -> int:
    """``u`` with each leaf state q replaced by ``mapping[q]``, rebuilt in ``builder``."""
    if u < 0:
        return u if u == INVALID else leaf(mapping[leaf_state(u)])
    r = memo.get(u)
    if r is None:
        var, lo, hi = nodes[u]
        r = builder.node(var, _relabel(nodes, mapping, builder, memo, lo),
                         _relabel(nodes, mapping, builder, memo, hi))
        memo[u] = r
    return r


def _leaves_in_order(nodes: Sequence[Node], root: int) -> list[int]:
    """Leaf states of a diagram, depth-first, low branch first, each once."""
    out: list[int] = []
    seen: set[int] = set()
    stack = [root]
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


def minimise(
    props: Sequence[str],
    nodes: Sequence[Node],
    roots: Sequence[int],
    accepting: frozenset[int],
    *,
    exclusive: Iterable[frozenset[str]] = (),
    initial: int = 0,
    name: str | None = None,
) -> DFA:
    """The minimal DFA of the automaton given by ``roots`` over ``nodes``.

    Only the states reachable from ``initial`` are kept.
    """
    # Reachable states, breadth-first.
    order = [initial]
    pos = {initial: 0}
    i = 0
    while i < len(order):
        for q in _leaves_in_order(nodes, roots[order[i]]):
            if q not in pos:
                pos[q] = len(order)
                order.append(q)
        i += 1
    block = {q: int(q in accepting) for q in order}
    count = len(set(block.values()))
    while True:
        builder = DiagramBuilder()
        memo: dict[int, int] = {}
        mapping = block
        signatures: dict[tuple[int, int], int] = {}
        new = {q: signatures.setdefault(
            (block[q], _relabel(nodes, mapping, builder, memo, roots[q])), len(signatures))
            for q in order}
        block = new
        if len(signatures) == count:
            break
        count = len(signatures)
    # Canonical numbering: breadth-first over blocks from the initial block.
    rep: dict[int, int] = {}
    for q in order:
        rep.setdefault(block[q], q)
    number = {block[initial]: 0}
    queue = [block[initial]]
    i = 0
    while i < len(queue):
        for q in _leaves_in_order(nodes, roots[rep[queue[i]]]):
            b = block[q]
            if b not in number:
                number[b] = len(queue)
                queue.append(b)
        i += 1
    final = DiagramBuilder()
    memo = {}
    mapping = {q: number[block[q]] for q in order}
    new_roots = tuple(_relabel(nodes, mapping, final, memo, roots[rep[b]]) for b in queue)
    new_accepting = frozenset(number[block[q]] for q in order if q in accepting)
    return DFA(props=tuple(props), accepting=new_accepting, nodes=final.nodes(),
               roots=new_roots, exclusive=tuple(exclusive), name=name)
