"""The DFA value: a small immutable automaton with symbolic transitions.

Each state's transition function is a decision diagram over the
propositions (in ``props`` order) whose leaves are successor states; all
states share one node table (:mod:`rlaf_spec.diagram`).  A step costs one
comparison per proposition the state actually reads, and the guards
(propositional formulas) are read off the diagrams as irredundant sums of
products, each ``(src, dst)`` guard once, memoised per diagram node.

``==`` and ``hash`` are structural (DESIGN 3.1): a minimal DFA is numbered
canonically, so over one alphabet two minimal DFAs are ``==`` exactly when
they accept the same language.  :meth:`DFA.equivalent` decides language
equality for any two DFAs.

Reading convention (DESIGN 3): the DFA starts in ``initial`` and reads the
trace letter by letter; after a non-empty trace it is in an accepting state
iff the trace satisfies the formula.  ``initial`` is never accepting.

>>> from rlaf_spec import compile
>>> dfa = compile("seq(a, b)")
>>> dfa.run([{"a"}, set(), {"b"}])
(0, 1, 1, 2)
>>> dfa.successors(0)
{0: '!a', 1: 'a'}
>>> compile("seq(a, b)") == compile("F(a & X F b)")
True
>>> compile("a").equivalent(compile("a", props=["a", "b"]))
True
"""

from __future__ import annotations

import gc
import itertools
import json
import math
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, NamedTuple

from rlaf_spec.bdd import BDD, FALSE, TRUE, Cube, exclusive_letters
from rlaf_spec.diagram import (
    INVALID,
    DiagramBuilder,
    Node,
    leaf,
    leaf_state,
    leaves_in_order,
)
from rlaf_spec.errors import RlafError, SpecError
from rlaf_spec.guards import ATOM, literals, parse_guard, show_cover
from rlaf_spec.minimise import minimise

__all__ = ["DFA", "Transition", "DiagramBuilder", "INVALID", "DEFAULT_MAX_STATES",
           "equivalent"]

#: Default size limit of a DFA (DESIGN 3): compiling or loading more states is an error.
DEFAULT_MAX_STATES = 100_000


class Transition(NamedTuple):
    """One edge of the DFA: ``src -> dst`` when ``guard`` holds."""

    src: int
    dst: int
    guard: str


@dataclass(frozen=True, eq=False)
class DFA:
    """A complete deterministic automaton over the letters of ``props``.

    Build one with :func:`rlaf_spec.compile` (minimal, canonically numbered:
    breadth-first from ``initial`` = 0) or :meth:`from_json`.  ``nodes`` is
    the shared diagram table (children before parents), ``roots[q]`` the
    diagram of state ``q``.
    """

    props: tuple[str, ...]
    accepting: frozenset[int]
    nodes: tuple[Node, ...] = field(repr=False)
    roots: tuple[int, ...] = field(repr=False)
    exclusive: tuple[frozenset[str], ...] = ()
    name: str | None = None
    initial: int = 0
    _key: tuple[Any, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # The automaton, not its name: what `==` and `hash` compare.
        key = (self.props, self.initial, self.accepting, self.roots, self.nodes,
               frozenset(self.exclusive))
        object.__setattr__(self, "_key", (hash(key), key))

    # -- running -------------------------------------------------------------
    @property
    def states(self) -> int:
        """The number of states, numbered ``0 .. states-1``."""
        return len(self.roots)

    def step(self, q: int, letter: Collection[str]) -> int:
        """The state after reading ``letter`` (the set of true propositions) in ``q``.

        Propositions outside ``props`` are ignored; a letter that breaks an
        exclusive group is an error.
        """
        u = self.roots[q]
        nodes, props = self.nodes, self.props
        while u >= 0:
            var, lo, hi = nodes[u]
            u = hi if props[var] in letter else lo
        if u == INVALID:
            raise RlafError(self._invalid_message(letter))
        return -u - 2

    def run(self, trace: Iterable[Collection[str]]) -> tuple[int, ...]:
        """The states visited: ``initial`` and one more per letter."""
        q = self.initial
        out = [q]
        for letter in trace:
            q = self.step(q, letter)
            out.append(q)
        return tuple(out)

    def accepts(self, trace: Sequence[Collection[str]]) -> bool:
        """Whether the (non-empty) trace satisfies the formula."""
        return len(trace) > 0 and self.run(trace)[-1] in self.accepting

    def step_table(self, letters: Sequence[Collection[str]]) -> list[list[int]]:
        """``table[q][i] = step(q, letters[i])``, for array-based products."""
        return [[self.step(q, a) for a in letters] for q in range(self.states)]

    def _invalid_message(self, letter: Collection[str]) -> str:
        for g in self.exclusive:
            both = sorted(p for p in g if p in letter)
            if len(both) > 1:
                return (f"letter {{{', '.join(sorted(letter))}}} makes {' and '.join(both)} "
                        f"true together, but they are declared exclusive")
        return f"letter {{{', '.join(sorted(letter))}}} is outside the alphabet"

    # -- transitions and guards -------------------------------------------------
    def successor_states(self, q: int) -> list[int]:
        """The states one letter leads to from ``q``, in diagram order (no guards)."""
        return leaves_in_order(self.nodes, [self.roots[q]])

    def edge_count(self) -> int:
        """The number of ``(src, dst)`` edges, counted without printing a guard."""
        return sum(len(self.successor_states(q)) for q in range(self.states))

    def successors(self, q: int) -> dict[int, str]:
        """``{dst: guard}`` for the edges out of ``q``, guards as minimised DNF."""
        table = _guards(self)
        return {dst: table.text(q, dst) for dst in table.dsts(q)}

    def transitions(self) -> tuple[Transition, ...]:
        """Every edge, ordered by source then destination."""
        return tuple(Transition(*e) for e in _guards(self).edges())

    def iter_transitions(self) -> Iterator[Transition]:
        """Every edge, ordered by source then destination, computed as it is consumed."""
        table = _guards(self)
        for q in range(self.states):
            for dst in table.dsts(q):
                yield Transition(q, dst, table.text(q, dst))

    def guard_letters(self, q: int, dst: int) -> list[dict[str, bool]]:
        """The guard of ``q -> dst`` as cubes: each a partial assignment of props."""
        covers = _guards(self).covers(q)
        return [{self.props[v]: val for v, val in cube} for cube in covers.get(dst, [])]

    # -- identity ---------------------------------------------------------------------
    def renamed(self, name: str | None) -> DFA:
        """The same automaton under another name."""
        return DFA(self.props, self.accepting, self.nodes, self.roots, self.exclusive,
                   name, self.initial)

    def equivalent(self, other: DFA) -> bool:
        """Language equality (letters outside either alphabet lead nowhere)."""
        return equivalent(self, other)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DFA):
            return NotImplemented
        return self is other or self._key == other._key

    def __hash__(self) -> int:
        h: int = self._key[0]
        return h

    def __repr__(self) -> str:
        named = f", name={self.name!r}" if self.name else ""
        return (f"DFA(states={self.states}, props={list(self.props)}, "
                f"accepting={sorted(self.accepting)}{named})")

    # -- JSON -----------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """The JSON form of DESIGN 3.1 (a dict; ``json.dumps`` it to write)."""
        out: dict[str, Any] = {
            "name": self.name,
            "props": list(self.props),
            "states": self.states,
            "initial": self.initial,
            "accepting": sorted(self.accepting),
            "transitions": _transition_dicts(_guards(self)),
        }
        if self.exclusive:
            out["exclusive"] = [sorted(g) for g in self.exclusive]
        return out

    def dumps(self, indent: int | None = 2) -> str:
        """``to_json()`` as text."""
        return json.dumps(self.to_json(), indent=indent)

    @classmethod
    def from_json(cls, data: Any, max_states: int = DEFAULT_MAX_STATES) -> DFA:
        """Rebuild (and re-minimise) a DFA from :meth:`to_json` output.

        Untrusted input is checked field by field; anything that is not a
        complete deterministic automaton in this form (the guards of each
        state must partition the alphabet), or has more than ``max_states``
        states, raises :class:`SpecError` saying what is wrong.  Time and
        memory are linear in the input (guards are bounded by a node budget).
        """
        return _from_json(data, max_states)


# -- guards ---------------------------------------------------------------------------

#: Fewest targets below a dominator for guards to be built on it (see _GuardTable.piece).
_HUB = 16


class _GuardTable:
    """Guards of one DFA: per diagram node, the letters leading to each leaf below it."""

    def __init__(self, dfa: DFA) -> None:
        self.dfa = dfa
        self.m = BDD()
        var = {p: i for i, p in enumerate(dfa.props)}
        self.invalid = self.m.not_(exclusive_letters(self.m, dfa.exclusive, var))
        self._reach: dict[int, dict[int, int]] = {}
        self._covers: dict[int, dict[int, list[Cube]]] = {}
        self._dom: dict[int, dict[int, int]] = {}  # node -> {target: dominator node or leaf}
        # node -> targets below both branches (as dict keys: a dict of ints, unlike a
        # set, is not tracked by the garbage collector; nor are _text's rows).
        self._both: dict[int, dict[int, None]] = {}
        self._paths: dict[tuple[int, int], int] = {}
        self._cubes: dict[int, dict[int, list[Cube]]] = {}
        self._texts: dict[int, dict[int, list[str]]] = {}
        self._cover_texts: dict[int, list[str]] = {}
        self._factored: dict[tuple[int, ...], list[Cube]] = {}
        self._factors: dict[int, tuple[int, ...]] = {FALSE: (FALSE,), TRUE: ()}
        self._factored_upto = 2  # nodes below this one are split (see factors)
        self._factor_map: dict[int, dict[int, tuple[int, ...]]] = {}
        self._merge: dict[tuple[int, tuple[int, ...], tuple[int, ...]], tuple[int, ...]] = {}
        self._factor_cover: dict[int, list[Cube]] = {}
        self._factor_texts: dict[int, list[str]] = {}
        self._g_texts: dict[tuple[int, ...], Sequence[str]] = {}
        self._text: dict[int, dict[int, str]] = {}  # q -> {dst: guard text}
        self._lits = literals(dfa.props)
        self._shared = _entered_twice(dfa.nodes, dfa.roots)
        self._levels = [var for var, _, _ in dfa.nodes]  # per node: its proposition index
        mk = self.m.mk
        # Per proposition index: (the BDD of its negative literal, of its positive one).
        self._literal_bdds = [(mk(v, TRUE, FALSE), mk(v, FALSE, TRUE))
                              for v in range(len(dfa.props))]
        # The same as one-factor tuples, to put in front of a branch's factors.
        self._literal_factor = [((f0,), (f1,)) for f0, f1 in self._literal_bdds]

    def reach(self, u: int) -> dict[int, int]:
        """``{leaf ref: BDD of the letters that lead from diagram ref u to it}``."""
        if u < 0:
            return {} if u == INVALID else {u: TRUE}
        return _bottom_up(self.dfa.nodes, self._reach, u, TRUE, self._reach_node)

    def _reach_node(self, n: int, low: dict[int, int], high: dict[int, int]) -> dict[int, int]:
        """:meth:`reach` of node ``n`` from its children's: ``mk(var, g, h)`` per target."""
        var = self.dfa.nodes[n][0]
        mk, unique = self.m.mk, self.m._unique
        # mk(var, g, h), with the unique table's hit (the usual case) inlined;
        # (g == h: no such entry, and mk returns g.)
        out = {t: unique.get((var, g, h)) or mk(var, g, h)
               for t, g in low.items() for h in (high.get(t, FALSE),)}
        for t, h in high.items():
            if t not in low:
                out[t] = unique.get((var, FALSE, h)) or mk(var, FALSE, h)
        return out

    def dsts(self, q: int) -> list[int]:
        """The states one letter leads to from ``q``, in increasing order."""
        return sorted(leaf_state(t) for t in self.targets(self.dfa.roots[q]))

    def covers(self, q: int) -> dict[int, list[Cube]]:
        """``{dst: cover of the guard of q -> dst}`` (don't-cares off the alphabet used)."""
        hit = self._covers.get(q)
        if hit is None:
            root = self.dfa.roots[q]
            if self.invalid == FALSE:
                hit = {leaf_state(t): list(_prefixed(*self.piece(root, t, False)))
                       for t in self.targets(root)}
            else:
                m, invalid = self.m, self.invalid
                hit = {leaf_state(t): m.isop(u, m.or_(u, invalid))
                       for t, u in self.reach(root).items()}
            self._covers[q] = hit
        return hit

    def targets(self, u: int) -> Collection[int]:
        """The leaf refs below diagram ref ``u``, finding each one's dominator on the way.

        Memoised per node: ``_dom[n][t]`` is the highest node below ``n`` that
        every path from ``n`` to target ``t`` crosses (a leaf ref if none but
        ``t``), and ``_both[n]`` the targets below both branches of ``n``.
        Where a target lies below one branch only, its guard is that
        branch's guard with one more literal; where a node ``d`` below
        dominates it, the guard is the letters from ``n`` to ``d`` (shared by
        every target below ``d``) times ``d``'s guard of the target (shared by
        every node above ``d``): over disjoint propositions, the product of
        two irredundant prime covers is one.  Only targets without such a
        node are split into factors on the diagram (:meth:`factor_map`).
        """
        if u < 0:
            return () if u == INVALID else (u,)
        return _bottom_up(self.dfa.nodes, self._dom, u, u, self._dominate_node)

    def _dominate_node(self, n: int, low: dict[int, int], high: dict[int, int]) -> dict[int, int]:
        """:meth:`targets` of node ``n`` from its children's: each target's dominator."""
        level, dom = self._levels, self._dom
        _, lo, hi = self.dfa.nodes[n]
        doms = dict.fromkeys(low, lo)
        both: dict[int, None] = {}
        self._both[n] = both
        for t in high:
            if t not in doms:
                doms[t] = hi
                continue
            both[t] = None
            # The meet: the highest node on both dominator chains of t, from lo
            # and from hi (walked level by level), or -1 if they share none.
            x, y = lo, hi
            while x >= 0 and y >= 0 and x != y:
                vx, vy = level[x], level[y]
                if vx <= vy:
                    x = dom[x][t]
                if vy <= vx:
                    y = dom[y][t]
            doms[t] = x if x == y and x >= 0 else -1
        return doms

    def piece(self, u: int, t: int, texts: bool) -> tuple[Any, Sequence[Any]]:
        """The guard from diagram ref ``u`` to leaf ``t`` as ``(prefix, base)``.

        The guard's cubes are ``prefix`` (a conjunction of literals: a cube,
        or with ``texts`` a cube text) joined with each cube of ``base``; see
        :func:`_prefixed` and :meth:`text`.  Built from memoised pieces as
        :meth:`targets` describes, so each piece (a cover, a text) is made
        once however many guards share it, and only the pieces a guard needs:
        the chain of nodes from ``u`` down through the dominators of ``t``.
        A node where ``t`` lies below one branch only adds its literal to the
        prefix, with no list built, so a chain of ``k`` literals above a
        cover of ``c`` cubes costs ``k`` short concatenations, not ``k * c``;
        the cubes are joined to their prefix once, where a product needs them
        or where the guard is written.  ``""`` is the empty cube's text.
        Pieces are memoised only on the nodes that two paths enter
        (``_shared``): a node with one parent is reached through it alone, so
        a second guard to the same target stops at a memoised piece above.
        """
        empty: Any = "" if texts else ()
        if u < 0:
            return empty, (empty,)
        nodes, both, dom, hub = self.dfa.nodes, self._both, self._dom, _HUB
        if u not in dom:
            self.targets(u)
        memo: dict[int, dict[int, Any]] = self._texts if texts else self._cubes
        shared = self._shared
        chain = []
        n = u
        while n >= 0:
            hit = memo.get(n)
            if hit is not None and t in hit:
                break
            # The node the guard of n -> t is built on (a leaf ref: none).  A
            # target below both branches uses its dominator only if that node
            # leads to at least _HUB targets: the letters from n to it are then
            # shared by that many guards, else they cost more than the guard's
            # own cover.
            d = dom[n][t]
            two = t in both[n]
            if two and d >= 0 and len(dom[d]) < hub:
                d = -1
            chain.append((n, d, two, hit))
            n = d
        prefix, base = memo[n][t] if n >= 0 else (empty, (empty,))
        neg, pos = self._lits
        for n, d, two, row in reversed(chain):
            if two:
                if d < 0:
                    fs = (self._factor_map.get(n) or self.factor_map(n))[t]
                else:
                    fs = self.factors(self._path(n, d, t))
                whole = ((self._g_texts.get(fs) or self.cover_texts(fs)) if texts
                         else self.cover(fs))
                if d < 0:
                    base = whole
                else:
                    below = _prefixed(prefix, base)
                    base = tuple([_join(a, b) for a in whole for b in below])
                prefix = empty
            else:
                var, lo, _ = nodes[n]
                if texts:
                    lit = neg[var] if d == lo else pos[var]
                    prefix = lit + " & " + prefix if prefix else lit
                else:
                    prefix = ((var, d != lo),) + prefix
            if row is not None:
                row[t] = (prefix, base)
            elif n in shared:
                memo[n] = {t: (prefix, base)}
        return prefix, base

    def _path(self, u: int, d: int, t: int) -> int:
        """The BDD of the letters that lead from diagram node ``u`` to node ``d``.

        ``t`` is a target below ``d``: a node that cannot reach ``t`` cannot
        reach ``d`` either, so the walk skips it (known from :meth:`targets`).
        Memoised per pair of nodes, so the paths to one ``d`` from every
        node above it are built once.
        """
        memo = self._paths
        hit = memo.get((u, d))
        if hit is not None:
            return hit
        nodes, mk, dom = self.dfa.nodes, self.m.mk, self._dom
        level = nodes[d][0]
        stack = [u]
        while stack:
            n = stack[-1]
            if (n, d) in memo:
                stack.pop()
                continue
            if n == d:
                memo[(n, d)] = TRUE
            elif n < 0 or nodes[n][0] >= level or t not in dom[n]:
                memo[(n, d)] = FALSE  # a leaf, at or below d's level and not d, or off t's paths
            else:
                var, lo, hi = nodes[n]
                r0, r1 = memo.get((lo, d)), memo.get((hi, d))
                if r0 is None or r1 is None:
                    if r1 is None:
                        stack.append(hi)
                    if r0 is None:
                        stack.append(lo)
                    continue
                memo[(n, d)] = mk(var, r0, r1)
            stack.pop()
        return memo[(u, d)]

    def cover(self, factors: tuple[int, ...]) -> list[Cube]:
        """An irredundant prime cover (no don't-cares) of the product of ``factors``.

        ``factors`` split a guard over disjoint sets of propositions
        (:meth:`factors`, :meth:`factor_map`: ``g = A & B & ...``, as in "no
        hazard, and grant 1 or no request 1, and ..."); over disjoint
        variables the product of irredundant prime covers is one, so the
        cover is the product of the factors' covers, each memoised: a factor
        shared by many edges is covered once, and a guard with ``k`` two-way
        factors costs its ``2^k`` cubes, not a cover search over its whole
        diagram.  Memoised per tuple of factors.
        """
        hit = self._factored.get(factors)
        if hit is not None:
            return hit
        m, memo = self.m, self._factor_cover
        cover: list[Cube] = [()]
        for f in factors:
            part = memo.get(f)
            if part is None:
                part = memo[f] = m.isop(f, f)
            cover = part if cover == [()] else [c + d for c in cover for d in part]
        self._factored[factors] = cover
        return cover

    def cover_texts(self, factors: tuple[int, ...]) -> Sequence[str]:
        """The cube texts of :meth:`cover` (memoised): each cube the factors' cube texts
        joined, factor by factor, without building or sorting the cubes themselves."""
        hit = self._g_texts.get(factors)
        if hit is not None:
            return hit
        memo, factor_texts = self._factor_texts, self._factor_texts_of
        # Runs of one-cube factors (literals, mostly) are joined once, not per cube.
        groups: list[Sequence[str]] = []
        run: list[str] = []
        for f in factors:
            part = memo.get(f) or factor_texts(f)
            if len(part) == 1:
                run.append(part[0])
                continue
            if run:
                groups.append((" & ".join(run),))
                run = []
            groups.append(part)
        if run:
            groups.append((" & ".join(run),))
        hit = (groups[0] if len(groups) == 1
               else tuple([" & ".join(p) for p in itertools.product(*groups)]))
        self._g_texts[factors] = hit
        return hit

    def _factor_texts_of(self, f: int) -> list[str]:
        """The cube texts of factor ``f``'s cover (memoised, as is the cover)."""
        cover = self._factor_cover.get(f)
        if cover is None:
            cover = self._factor_cover[f] = self.m.isop(f, f)
        out = self._factor_texts[f] = self._texts_of(cover)
        return out

    def factor_map(self, u: int) -> dict[int, tuple[int, ...]]:
        """``{leaf ref: factors(reach(u)[leaf])}``, computed on the diagram itself.

        The guards' BDDs are not built: children first, a target below one
        branch of node ``n`` only gets ``n``'s literal in front of that
        branch's factors, a target below both branches with the same factors
        (the same function: the decomposition is unique) keeps them, and
        otherwise the two tuples are merged as :meth:`factors` merges the
        cofactors of a BDD node (:meth:`_merged`, memoised per node variable
        and pair of tuples).  By induction from the leaves (``()``, true) each
        tuple is exactly :meth:`factors` of that guard's BDD.  One pass per
        node over its targets, children first, on an explicit stack: a tuple
        per (node, target) where the BDD route paid a BDD node and then its
        split.
        """
        if u < 0:
            return {} if u == INVALID else {u: ()}
        return _bottom_up(self.dfa.nodes, self._factor_map, u, (), self._split_node)

    def _split_node(self, n: int, low: dict[int, tuple[int, ...]],
                    high: dict[int, tuple[int, ...]]) -> dict[int, tuple[int, ...]]:
        """:meth:`factor_map` of node ``n`` from its children's."""
        var = self.dfa.nodes[n][0]
        neg, pos = self._literal_factor[var]
        merge = self._merge
        out = {}
        for t, d0 in low.items():
            d1 = high.get(t)
            if d1 is None:
                out[t] = neg + d0
            elif d0 == d1:
                out[t] = d0
            else:
                key = (var, d0, d1)
                f = merge.get(key)
                if f is None:
                    f = merge[key] = self._merged(var, d0, d1)
                out[t] = f
        for t, d1 in high.items():
            if t not in low:
                out[t] = pos + d1
        return out

    def _merged(self, x: int, d0: tuple[int, ...], d1: tuple[int, ...]) -> tuple[int, ...]:
        """The factors of ``x ? (product of d1) : (product of d0)``, for ``d0 != d1``.

        The same steps as :meth:`factors` on a node whose cofactors split
        into ``d0`` and ``d1``: the common factors stay, the rest of each
        side is one factor, ``x`` above it; with none in common, the node
        itself is the one factor (its BDD built from the two products).
        """
        m = self.m
        and_ = m.and_
        common = set(d0).intersection(d1)
        a0, a1 = TRUE, TRUE
        for f in reversed(d0):  # bottom-up: each conjunction meets disjoint supports
            if f not in common:
                a0 = and_(f, a0)
        for f in reversed(d1):
            if f not in common:
                a1 = and_(f, a1)
        # x is above every variable of a0 and a1.
        out = (m.mk(x, a0, a1), *[f for f in d0 if f in common])
        return out

    def factors(self, g: int) -> tuple[int, ...]:
        """The finest split of ``g`` into factors over disjoint supports (memoised per node).

        Disjoint-support decompositions are unique, and a factor over the
        block ``X`` is ``g`` with the other variables quantified away, so a
        factor of both cofactors of ``g`` on its top variable ``x`` is the
        same BDD node in both: those common factors are factors of ``g``, and
        what is left, ``x ? (the rest of g1) : (the rest of g0)``, is one
        factor (it cannot split further, or the split would be common too).
        A cofactor ``false`` makes ``x`` a literal factor of its own.  A
        node's children are older than it, so one pass over the manager's
        nodes in creation order, from where the last call stopped up to
        ``g``, meets children first: each node is split once, with no stack,
        and the nodes made meanwhile (the new factors) are newer than ``g``.
        """
        memo = self._factors
        hit = memo.get(g)
        if hit is not None:
            return hit
        m = self.m
        var, low, high = m._var, m._lo, m._hi
        literal = self._literal_bdds
        for n in range(self._factored_upto, g + 1):
            if n in memo:
                continue
            f0, f1 = low[n], high[n]
            if f0 == FALSE:  # a literal factor, and the factors of the other cofactor
                memo[n] = (literal[var[n]][1], *memo[f1])
                continue
            if f1 == FALSE:
                memo[n] = (literal[var[n]][0], *memo[f0])
                continue
            d0, d1 = memo[f0], memo[f1]
            # With no factor in common the node is its own one factor (what _merged would
            # rebuild from the two products: the same node).
            memo[n] = self._merged(var[n], d0, d1) if set(d0).intersection(d1) else (n,)
        self._factored_upto = g + 1
        return memo[g]

    def edges(self) -> list[tuple[int, int, str]]:
        """Every ``(src, dst, guard text)``, ordered by source then destination.

        Built with the cyclic garbage collector paused: the tables are
        thousands of containers that never form a cycle, which the collector
        would otherwise re-scan as they grow, for nothing (a third of the
        time on the largest DFAs).  Reference counting frees memory as usual.
        Once every text is memoised, the scratch tables that built them are
        dropped (:meth:`_drop_scratch`), before the collector runs again.
        """
        with _collector_paused():
            text = self.text
            out = [(q, dst, text(q, dst)) for q in range(self.dfa.states)
                   for dst in self.dsts(q)]
            self._drop_scratch()
            return out

    def _drop_scratch(self) -> None:
        """Empty the memos of pieces, factor tuples and their texts, per (node, target).

        They only serve to build the texts of :meth:`text`, now all memoised,
        and on the largest DFAs they are a million tuples (746,372 factor
        tuples on respavoid_8), which the collector's first passes after the
        pause would traverse for nothing: freeing them is cheaper.  A later
        :meth:`covers` rebuilds what it needs; ``_factor_cover`` stays (the
        keys of ``_cover_texts`` are the ids of its lists).
        """
        for memo in (self._factor_map, self._merge, self._texts, self._g_texts, self._paths):
            memo.clear()

    def text(self, q: int, dst: int) -> str:
        """The guard of ``q -> dst`` as text (memoised)."""
        row = self._text.get(q)
        if row is None:
            row = self._text[q] = {}
        hit = row.get(dst)
        if hit is None:
            if self.invalid == FALSE:
                prefix, base = self.piece(self.dfa.roots[q], leaf(dst), True)
                if len(base) == 1 and not base[0]:  # the empty cube
                    hit = prefix or "true"
                elif prefix:
                    # The prefix joined with every cube of base, in one join.
                    hit = prefix + " & " + (" | " + prefix + " & ").join(base)
                else:
                    hit = " | ".join(base)
            else:
                hit = show_cover(self.dfa.props, self.covers(q)[dst], self._lits)
            row[dst] = hit
        return hit

    def _texts_of(self, cover: list[Cube]) -> list[str]:
        """The cube texts of a memoised cover (the same list object: keyed by identity)."""
        hit = self._cover_texts.get(id(cover))
        if hit is None:
            neg, pos = self._lits
            hit = [" & ".join([pos[v] if val else neg[v] for v, val in sorted(c)])
                   for c in cover]
            self._cover_texts[id(cover)] = hit
        return hit


def _prefixed(prefix: Any, base: Sequence[Any]) -> Sequence[Any]:
    """The cubes of a piece: ``prefix`` joined with each cube of ``base``."""
    if not prefix:
        return base
    if isinstance(prefix, tuple):
        return tuple([prefix + b for b in base])
    return tuple([prefix + " & " + b if b else prefix for b in base])


def _join(a: Any, b: Any) -> Any:
    """The product of two cubes: tuples concatenated, or texts joined with ``&``."""
    if isinstance(a, tuple):
        return a + b
    return a + " & " + b if a and b else a or b


def _entered_twice(nodes: Sequence[Node], roots: Sequence[int]) -> set[int]:
    """The diagram nodes with two or more entries: parents' branches and states' roots."""
    once: set[int] = set()
    twice: set[int] = set()
    for u in itertools.chain(roots, itertools.chain.from_iterable(
            (lo, hi) for _, lo, hi in nodes)):
        if u >= 0:
            (twice if u in once else once).add(u)
    return twice


def _bottom_up(nodes: Sequence[Node], memo: dict[int, Any], u: int, unit: Any,
               combine: Callable[[int, Any, Any], Any]) -> Any:
    """``memo[u]`` for diagram node ``u``, the nodes below it first (an explicit stack).

    The one post-order walk of the guard tables: a node's value is
    ``combine(n, low, high)`` of its children's, a leaf's ``{leaf: unit}``
    (``{}`` for INVALID); every node's value is memoised in ``memo``.
    """
    stack = [u]
    while stack:
        n = stack[-1]
        if n in memo:
            stack.pop()
            continue
        _, lo, hi = nodes[n]
        low = memo.get(lo) if lo >= 0 else ({} if lo == INVALID else {lo: unit})
        high = memo.get(hi) if hi >= 0 else ({} if hi == INVALID else {hi: unit})
        if low is None or high is None:
            if high is None:
                stack.append(hi)
            if low is None:
                stack.append(lo)
            continue
        stack.pop()
        memo[n] = combine(n, low, high)
    return memo[u]


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector for the block (if it was running)."""
    running = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if running:
            gc.enable()


def _transition_dicts(table: _GuardTable) -> list[dict[str, Any]]:
    """``to_json``'s transitions, built in the collector pause of the edges (see edges)."""
    with _collector_paused():
        return [{"src": q, "dst": dst, "guard": guard} for q, dst, guard in table.edges()]


@lru_cache(maxsize=8)
def _guards(dfa: DFA) -> _GuardTable:
    # Memoised by the function, keyed by the (hashable, immutable) DFA.
    return _GuardTable(dfa)


# -- language equivalence -----------------------------------------------------------

def equivalent(d1: DFA, d2: DFA) -> bool:
    """Language equivalence, by a breadth-first walk of the product.

    Letters outside either alphabet lead to a dead, rejecting state.
    """
    Pair = tuple[int | None, int | None]
    start: Pair = (d1.initial, d2.initial)
    seen = {start}
    todo = [start]

    def accepting(d: DFA, q: int | None) -> bool:
        return q is not None and q in d.accepting

    while todo:
        q1, q2 = todo.pop()
        if accepting(d1, q1) != accepting(d2, q2):
            return False
        r1 = d1.roots[q1] if q1 is not None else INVALID
        r2 = d2.roots[q2] if q2 is not None else INVALID
        for a, b in _joint_leaves(d1, r1, d2, r2):
            # None stands for the dead state that letters off the alphabet reach.
            pair: Pair = (None if a == INVALID else leaf_state(a),
                          None if b == INVALID else leaf_state(b))
            if pair not in seen:
                seen.add(pair)
                todo.append(pair)
    return True


def _joint_leaves(d1: DFA, u1: int, d2: DFA, u2: int) -> set[tuple[int, int]]:
    """Pairs of leaves reachable under a common letter (diagrams ordered by name)."""
    out: set[tuple[int, int]] = set()
    seen: set[tuple[int, int]] = set()
    stack = [(u1, u2)]
    while stack:
        a, b = stack.pop()
        if (a, b) in seen:
            continue
        seen.add((a, b))
        if a < 0 and b < 0:
            out.add((a, b))
            continue
        na = d1.props[d1.nodes[a][0]] if a >= 0 else None
        nb = d2.props[d2.nodes[b][0]] if b >= 0 else None
        if na is not None and (nb is None or na < nb):
            _, lo, hi = d1.nodes[a]
            stack += [(lo, b), (hi, b)]
        elif nb is not None and (na is None or nb < na):
            _, lo, hi = d2.nodes[b]
            stack += [(a, lo), (a, hi)]
        else:
            _, lo1, hi1 = d1.nodes[a]
            _, lo2, hi2 = d2.nodes[b]
            stack += [(lo1, lo2), (hi1, hi2)]
    return out


# -- reading JSON ---------------------------------------------------------------------

def _bad(message: str) -> SpecError:
    return SpecError(f"not a DFA in rlaf's JSON form: {message}")


def _int(value: Any, what: str, lo: int, hi: int) -> int:
    """An integer in ``lo..hi`` (bools, floats and strings are refused)."""
    if type(value) is not int:
        raise _bad(f"{what} must be an integer, got {_short(value)}")
    if not lo <= value <= hi:
        raise _bad(f"{what} must be in {lo}..{hi}, got {value}")
    return value


def _list(value: Any, what: str) -> list[Any]:
    if type(value) is not list:
        raise _bad(f"{what} must be a list, got {_short(value)}")
    return value


def _short(value: Any) -> str:
    text = repr(value) if not isinstance(value, str) else json.dumps(value)
    return f"{type(value).__name__} {text[:40]}"


def _from_json(data: Any, max_states: int) -> DFA:
    if not isinstance(data, dict):
        raise _bad(f"expected an object, got {_short(data)}")
    for key in ("props", "states", "accepting", "transitions"):
        if key not in data:
            raise _bad(f"the field `{key}` is missing")
    name = data.get("name")
    if name is not None and not isinstance(name, str):
        raise _bad(f"`name` must be a string or null, got {_short(name)}")
    raw_props = _list(data["props"], "`props`")
    for p in raw_props:
        if not isinstance(p, str) or not ATOM.match(p) or p in ("true", "false"):
            raise _bad(f"each prop must be a lower-case name, got {_short(p)}")
    props = tuple(sorted(raw_props))
    if len(set(props)) != len(props):
        raise _bad("`props` names a proposition twice")
    if not isinstance(max_states, int) or max_states < 1:
        raise SpecError(f"max_states must be a positive integer, got {max_states!r}")
    n = _int(data["states"], "`states`", 1, max_states)
    initial = _int(data.get("initial", 0), "`initial`", 0, n - 1)
    accepting = frozenset(_int(q, "an accepting state", 0, n - 1)
                          for q in _list(data["accepting"], "`accepting`"))
    groups = []
    for g in _list(data.get("exclusive", []), "`exclusive`"):
        members = _list(g, "an exclusive group")
        for p in members:
            if not isinstance(p, str) or p not in props:
                raise _bad(f"exclusive group names {_short(p)}, which is not among the props")
        groups.append(frozenset(members))
    exclusive = tuple(groups)
    m = BDD()
    var = {p: i for i, p in enumerate(props)}
    allowed = exclusive_letters(m, exclusive, var)
    guards: list[dict[int, int]] = [{} for _ in range(n)]
    for t in _list(data["transitions"], "`transitions`"):
        if not isinstance(t, dict) or not {"src", "dst", "guard"} <= t.keys():
            raise _bad(f"a transition must have `src`, `dst` and `guard`, got {_short(t)}")
        src = _int(t["src"], "a transition's `src`", 0, n - 1)
        dst = _int(t["dst"], "a transition's `dst`", 0, n - 1)
        if not isinstance(t["guard"], str):
            raise _bad(f"a guard must be a string, got {_short(t['guard'])}")
        u = m.and_(parse_guard(m, t["guard"], var), allowed)
        out = guards[src]
        out[dst] = m.or_(out.get(dst, FALSE), u)
    builder = DiagramBuilder()
    roots = [_diagram(m, q, guards[q], allowed, builder) for q in range(n)]
    nodes, new_roots, new_accepting = minimise(builder.nodes(), roots, accepting, initial)
    return DFA(props, new_accepting, nodes, new_roots, exclusive, name)


def _diagram(m: BDD, q: int, guards: dict[int, int], allowed: int,
             builder: DiagramBuilder) -> int:
    """Decision diagram choosing among the guards out of ``q`` (INVALID off the alphabet).

    Each guard becomes a partial diagram (INVALID where it is false); the
    partial diagrams are merged pairwise, balanced, so the work is about the
    size of the result times the log of the number of edges.  Two guards
    true on one letter are an overlap; a letter of the alphabet that no
    guard takes is a gap.
    """
    parts = [_partial(m, u, leaf(d), builder) for d, u in guards.items() if u != FALSE]
    if not parts:
        raise SpecError(f"not a DFA: state {q} has no transition (the guards out of a "
                        "state must cover the alphabet)")
    while len(parts) > 1:
        parts = [_merge(q, parts[i], parts[i + 1], builder) if i + 1 < len(parts)
                 else parts[i] for i in range(0, len(parts), 2)]
    root = parts[0]
    _check_cover(m, q, root, allowed, builder)
    return root


def _partial(m: BDD, u: int, target: int, builder: DiagramBuilder) -> int:
    memo = {FALSE: INVALID, TRUE: target}
    stack = [u]
    while stack:
        n = stack[-1]
        if n in memo:
            stack.pop()
            continue
        lo, hi = m.low(n), m.high(n)
        pending = [c for c in (lo, hi) if c not in memo]
        if pending:
            stack += pending
            continue
        stack.pop()
        memo[n] = builder.node(m.top(n), memo[lo], memo[hi])
    return memo[u]


def _merge(q: int, a: int, b: int, builder: DiagramBuilder) -> int:
    """The union of two partial diagrams with disjoint domains."""
    nodes = builder._nodes
    memo: dict[tuple[int, int], int] = {}
    stack = [(a, b)]
    while stack:
        key = stack[-1]
        if key in memo:
            stack.pop()
            continue
        x, y = key
        if x == INVALID or y == INVALID:
            memo[key] = y if x == INVALID else x
            stack.pop()
            continue
        if x < 0 and y < 0:
            raise SpecError(f"not a DFA: the guards out of state {q} overlap (to states "
                            f"{leaf_state(x)} and {leaf_state(y)} on a common letter)")
        vx = nodes[x][0] if x >= 0 else math.inf
        vy = nodes[y][0] if y >= 0 else math.inf
        v = min(vx, vy)
        x0, x1 = (nodes[x][1], nodes[x][2]) if vx == v else (x, x)
        y0, y1 = (nodes[y][1], nodes[y][2]) if vy == v else (y, y)
        r0, r1 = memo.get((x0, y0)), memo.get((x1, y1))
        if r0 is None or r1 is None:
            stack += [k for k, r in (((x1, y1), r1), ((x0, y0), r0)) if r is None]
            continue
        stack.pop()
        memo[key] = builder.node(int(v), r0, r1)
    return memo[(a, b)]


def _check_cover(m: BDD, q: int, root: int, allowed: int, builder: DiagramBuilder) -> None:
    """Every letter of the alphabet (``allowed``) reaches a state from ``root``."""
    nodes = builder._nodes
    seen: set[tuple[int, int]] = set()
    stack = [(root, allowed)]
    while stack:
        key = stack.pop()
        if key in seen:
            continue
        seen.add(key)
        u, a = key
        if a == FALSE:
            continue
        if u == INVALID:
            raise SpecError(f"not a DFA: the guards out of state {q} do not cover the "
                            "alphabet (some letter has no transition)")
        if u < 0:
            continue
        var, lo, hi = nodes[u]
        va = m.top(a)
        if va < var:
            stack += [(u, m.low(a)), (u, m.high(a))]
        else:
            a0, a1 = (m.low(a), m.high(a)) if va == var else (a, a)
            stack += [(lo, a0), (hi, a1)]
