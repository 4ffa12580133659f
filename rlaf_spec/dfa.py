"""The DFA value: a small immutable automaton with symbolic transitions.

Each state's transition function is a decision diagram over the
propositions (in ``props`` order) whose leaves are successor states, so a
step costs one comparison per proposition the state actually reads, and the
guards (propositional formulas) are read off the diagram as irredundant
sums of products.  ``==`` is language equivalence.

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
"""

from __future__ import annotations

import json
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from rlaf_spec.bdd import BDD, FALSE, TRUE, exclusive_letters
from rlaf_spec.errors import RlafError, SpecError

__all__ = ["DFA", "Transition", "DiagramBuilder", "INVALID"]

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
        if lo == hi:
            return lo
        key = (var, lo, hi)
        ref = self._unique.get(key)
        if ref is None:
            ref = len(self._nodes)
            self._nodes.append(key)
            self._unique[key] = ref
        return ref

    def nodes(self) -> tuple[Node, ...]:
        return tuple(self._nodes)


class Transition(NamedTuple):
    """One edge of the DFA: ``src -> dst`` when ``guard`` holds."""

    src: int
    dst: int
    guard: str


@dataclass(frozen=True, eq=False)
class DFA:
    """A complete deterministic automaton over the letters of ``props``.

    Build one with :func:`rlaf_spec.compile` (minimal, canonically numbered:
    breadth-first from ``initial`` = 0) or :meth:`from_json`.
    """

    props: tuple[str, ...]
    accepting: frozenset[int]
    nodes: tuple[Node, ...] = field(repr=False)
    roots: tuple[int, ...] = field(repr=False)
    exclusive: tuple[frozenset[str], ...] = ()
    name: str | None = None
    initial: int = 0
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False)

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
    def successors(self, q: int) -> dict[int, str]:
        """``{dst: guard}`` for the edges out of ``q``, guards as minimised DNF."""
        key = f"succ{q}"
        if key not in self._cache:
            self._cache[key] = {dst: _show_cover(self.props, cover)
                                for dst, cover in sorted(self._covers(q).items())}
        return dict(self._cache[key])

    def transitions(self) -> tuple[Transition, ...]:
        """Every edge, ordered by source then destination."""
        return tuple(Transition(q, d, g) for q in range(self.states)
                     for d, g in sorted(self.successors(q).items()))

    def guard_letters(self, q: int, dst: int) -> list[dict[str, bool]]:
        """The guard of ``q -> dst`` as cubes: each a partial assignment of props."""
        covers = self._covers(q)
        return [{self.props[v]: val for v, val in cube} for cube in covers.get(dst, [])]

    def _covers(self, q: int) -> dict[int, list[tuple[tuple[int, bool], ...]]]:
        """Per successor of ``q``, its guard as an irredundant cover (cached)."""
        key = ("cover", q)
        if key not in self._cache:
            self._cache[key] = self._compute_covers(q)
        covers: dict[int, list[tuple[tuple[int, bool], ...]]] = self._cache[key]
        return covers

    def _compute_covers(self, q: int) -> dict[int, list[tuple[tuple[int, bool], ...]]]:
        m, invalid = self._guard_bdds()
        memo: dict[tuple[int, int], int] = {}

        def reach(u: int, target: int) -> int:
            """The BDD of the letters that lead from diagram node ``u`` to ``target``."""
            if u < 0:
                return TRUE if u == target else FALSE
            k = (u, target)
            r = memo.get(k)
            if r is None:
                var, lo, hi = self.nodes[u]
                r = m.mk(var, reach(lo, target), reach(hi, target))
                memo[k] = r
            return r

        root = self.roots[q]
        per_target = {leaf_state(t): reach(root, t) for t in self._leaves(root) if t != INVALID}
        # Letters off the alphabet are don't-cares: they let guards shrink.
        return {d: m.isop(u, m.or_(u, invalid)) for d, u in sorted(per_target.items())}

    def _guard_bdds(self) -> tuple[BDD, int]:
        if "bdd" not in self._cache:
            m = BDD()
            var = {p: i for i, p in enumerate(self.props)}
            invalid = m.not_(exclusive_letters(m, self.exclusive, var))
            self._cache["bdd"] = (m, invalid)
        return self._cache["bdd"]

    def _leaves(self, root: int) -> set[int]:
        out: set[int] = set()
        stack, seen = [root], set()
        while stack:
            u = stack.pop()
            if u < 0:
                out.add(u)
            elif u not in seen:
                seen.add(u)
                stack.extend(self.nodes[u][1:])
        return out

    # -- identity ---------------------------------------------------------------------
    def renamed(self, name: str | None) -> DFA:
        """The same automaton under another name."""
        return replace(self, name=name, _cache={})

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DFA):
            return NotImplemented
        return equivalent(self, other)

    def __hash__(self) -> int:
        # Equal languages have minimal DFAs of one shape; keep it coarse and
        # consistent with language equivalence.
        return hash(bool(self.accepting))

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
            "transitions": [{"src": t.src, "dst": t.dst, "guard": t.guard}
                            for t in self.transitions()],
        }
        if self.exclusive:
            out["exclusive"] = [sorted(g) for g in self.exclusive]
        return out

    def dumps(self, indent: int | None = 2) -> str:
        """``to_json()`` as text."""
        return json.dumps(self.to_json(), indent=indent)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> DFA:
        """Rebuild (and re-minimise) a DFA from :meth:`to_json` output.

        The guards of each state must partition the alphabet; anything else is
        a :class:`SpecError` naming the state.
        """
        from rlaf_spec.minimise import minimise
        from rlaf_spec.parser import parse

        try:
            props = tuple(sorted(data["props"]))
            n = int(data["states"])
            initial = int(data.get("initial", 0))
            accepting = {int(q) for q in data["accepting"]}
            edges = [(int(t["src"]), int(t["dst"]), str(t["guard"])) for t in data["transitions"]]
            exclusive = tuple(frozenset(g) for g in data.get("exclusive", ()))
        except (KeyError, TypeError, ValueError) as exc:
            raise SpecError(f"not a DFA in rlaf's JSON form: {exc}") from None
        m = BDD()
        var = {p: i for i, p in enumerate(props)}
        allowed = exclusive_letters(m, exclusive, var)
        guards: list[dict[int, int]] = [{} for _ in range(n)]
        for src, dst, text in edges:
            if not (0 <= src < n and 0 <= dst < n):
                raise SpecError(f"transition {src} -> {dst} names a state outside 0..{n - 1}")
            u = m.and_(_guard_bdd(m, parse(text), var), allowed)
            guards[src][dst] = m.or_(guards[src].get(dst, FALSE), u)
        builder = DiagramBuilder()
        roots = []
        for q in range(n):
            seen = FALSE
            for u in guards[q].values():
                if m.and_(seen, u) != FALSE:
                    raise SpecError(f"the guards out of state {q} overlap: not deterministic")
                seen = m.or_(seen, u)
            if seen != allowed:
                raise SpecError(f"the guards out of state {q} do not cover the alphabet")
            roots.append(_diagram(m, guards[q], allowed, builder))
        # Renumber so that `initial` is state 0, as everywhere else.
        return minimise(props, builder.nodes(), roots, frozenset(accepting), exclusive=exclusive,
                        initial=initial, name=data.get("name"))


def _guard_bdd(m: BDD, f: Any, var: dict[str, int]) -> int:
    from rlaf_spec.formula import And, Atom, FalseF, Iff, Implies, Not, Or, TrueF

    match f:
        case Atom(name):
            if name not in var:
                raise SpecError(f"guard uses `{name}`, which is not among the props")
            return m.var(var[name])
        case TrueF():
            return TRUE
        case FalseF():
            return FALSE
        case Not(g):
            return m.not_(_guard_bdd(m, g, var))
        case And(a, b):
            return m.and_(_guard_bdd(m, a, var), _guard_bdd(m, b, var))
        case Or(a, b):
            return m.or_(_guard_bdd(m, a, var), _guard_bdd(m, b, var))
        case Implies(a, b):
            return m.or_(m.not_(_guard_bdd(m, a, var)), _guard_bdd(m, b, var))
        case Iff(a, b):
            return m.iff(_guard_bdd(m, a, var), _guard_bdd(m, b, var))
    raise SpecError(f"a guard must be propositional, got `{f}`")


def _diagram(m: BDD, guards: dict[int, int], allowed: int, builder: DiagramBuilder) -> int:
    """Decision diagram choosing among disjoint guards (INVALID off the alphabet)."""
    items = tuple(guards.items())

    def go(gs: tuple[tuple[int, int], ...], a: int) -> int:
        if a == FALSE:
            return INVALID
        live = [(d, u) for d, u in gs if u != FALSE]
        if a == TRUE and len(live) == 1:  # the guards were checked to cover `allowed`
            return leaf(live[0][0])
        v = min([m.top(u) for _, u in live] + [m.top(a)])

        def co(u: int, hi: bool) -> int:
            return (m.high(u) if hi else m.low(u)) if m.top(u) == v else u

        return builder.node(v, go(tuple((d, co(u, False)) for d, u in live), co(a, False)),
                            go(tuple((d, co(u, True)) for d, u in live), co(a, True)))

    return go(items, allowed)


def _show_cover(props: Sequence[str], cover: Sequence[tuple[tuple[int, bool], ...]]) -> str:
    if not cover:
        return "false"
    terms = []
    for cube in cover:
        if not cube:
            return "true"
        terms.append(" & ".join(props[v] if val else f"!{props[v]}" for v, val in sorted(cube)))
    return " | ".join(terms)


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
