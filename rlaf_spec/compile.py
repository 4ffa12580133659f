"""The compiler: an LTLf formula to a complete, deterministic, minimal DFA.

Construction by symbolic progression.  A DFA state is a boolean function of
*obligations* about the rest of the trace: ``S(f)`` ("there is a next
position and ``f`` holds there", from strong operators) and ``W(f)`` ("if
there is a next position, ``f`` holds there").  Reading a letter replaces
each obligation by the progression of its formula, a BDD over the letter's
propositions and new obligations; the trace may end after a letter, and the
state reached accepts iff its function is true with every ``S`` false and
every ``W`` true.  States are canonical BDDs, so equal functions are one
state; the Moore refinement in :mod:`rlaf_spec.minimise` then merges states
with equal residual languages.

Letters are never enumerated: the propositions are the top BDD variables, so
the progression of a state *is* a decision diagram over the letters whose
leaves are the successor states, and its size follows the propositions the
state actually reads, not ``2^|AP|``.

The sequence sugar gets its own, *deterministic* matcher.  A pattern started
at a position may complete at several later positions, but one that starts
later completes at a subset of those times (DESIGN 2.2), and what follows a
pattern inside ``seq`` is again a pattern.  So completing every item as
early as possible loses nothing: a matcher state says which items are done
(``all``) or which item is running (``seq``), and reading a letter moves it
to exactly one next state.  ``all(p1, ..., pn)`` has one matcher state per
set of pending items, and a state's move is the product of two moves: those
of the states with half of its pending items each (split by the first
proposition each item reads), memoised on pairs of diagram nodes, so that
states sharing a half share its work.  Where ``all`` is used as a formula
rather than inside ``seq``, only "each item completes somewhere" matters, and
it is compiled as the conjunction of its items (``F p`` for an event), one
obligation each, with no matcher state per set of pending items.  The moves of
``seq`` states and of one-item ``all`` states rename the leaves of an inner
move; the renamed nodes are memoised per ``seq`` position across states.

States are numbered, and their diagrams built, in the order minimisation
numbers them (breadth-first, low branch first), and the initial state is
written like the others (``S`` pushed through ``&`` and ``|``): where no two
states merge, minimisation returns the construction as it is.

Nothing here recurses on the formula or on a diagram: every pass keeps an
explicit stack, so formulas nested 100,000 deep compile (or stop at a size
limit) without touching Python's recursion limit.  Sizes are bounded:
``max_states`` states before minimisation, ``max_states`` matcher states,
and a node budget for the decision diagrams that grows with ``max_states``;
each limit stops the construction with a :class:`StateLimitError`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from rlaf_spec.bdd import BDD, FALSE, TRUE, exclusive_letters
from rlaf_spec.dfa import DEFAULT_MAX_STATES, DFA
from rlaf_spec.diagram import INVALID, DiagramBuilder, leaf
from rlaf_spec.errors import SpecNameError, SpecValueError, StateLimitError
from rlaf_spec.formula import (
    AllOf,
    Always,
    And,
    Atom,
    Eventually,
    FalseF,
    Formula,
    Iff,
    Implies,
    Last,
    Next,
    Not,
    Or,
    Release,
    Repeat,
    Seq,
    TrueF,
    Until,
    WeakNext,
    WeakUntil,
    atoms,
    is_propositional,
)
from rlaf_spec.minimise import minimise
from rlaf_spec.parser import parse

__all__ = ["compile", "DEFAULT_MAX_STATES", "node_budget"]

_STRONG, _WEAK = True, False
# Obligation k is BDD variable _BASE - k: below every proposition, and each
# new obligation closest to the propositions, so that adding one to a
# function (F F F ... a) touches only the top of its BDD.
_BASE = 1 << 48

# Matcher states are interned as integers; _DONE is "the pattern completed".
_DONE = 0


def _flat(f: Formula) -> list[Formula]:
    """The operands of a chain of ``&`` (or of ``|``) under ``f``, left to right."""
    kind = type(f)
    out: list[Formula] = []
    stack = [f]
    while stack:
        g = stack.pop()
        if type(g) is kind:
            stack += reversed(g.children())
        else:
            out.append(g)
    return out


def node_budget(max_states: int) -> int:
    """The decision-diagram node budget of a compile under ``max_states``.

    About 5 nodes per allowed state, at least 200,000 and at most
    2,000,000.  A node costs about 230 bytes with its share of the tables,
    so under the default ``max_states`` a blow-up stops at 500,000 nodes,
    near 120 MB (plus caches, each emptied at a quarter of the budget);
    the largest DFAs of the benchmarks need 8 nodes per state for 16,384
    states (``all`` of 14), 1 per state for a 50,000-state chain, and at
    most 55,000 nodes for a few hundred states over 18 propositions.
    """
    return min(2_000_000, max(200_000, 5 * max_states))


@dataclass(frozen=True, slots=True, eq=False, repr=False)
class _Pattern(Formula):
    """Internal formula node: "the matcher in this state completes somewhere"."""

    state: int


class _Progressions(dict[int, int]):
    """Obligation variable -> the progression of its formula, computed when first asked for."""

    def __init__(self, compiler: _Compiler) -> None:
        super().__init__()
        self.compiler = compiler

    def __missing__(self, v: int) -> int:
        c = self.compiler
        _, f = c.obligations[_BASE - v]
        value = self[v] = c.prog(f)
        return value


class _Compiler:
    def __init__(self, props: Sequence[str], exclusive: tuple[frozenset[str], ...],
                 max_states: int) -> None:
        self.props = tuple(props)
        self.exclusive_groups = exclusive
        self.max_states = max_states
        self.budget = node_budget(max_states)
        self.m = BDD(max_nodes=self.budget)
        self.prop_var = {p: i for i, p in enumerate(self.props)}
        self.n_props = len(self.props)
        # Obligations: variable _BASE - k is obligation k = (strength, formula).
        self.obligations: list[tuple[bool, Formula]] = []
        self.strong: list[bool] = []
        self.obligation_var: dict[tuple[bool, Formula], int] = {}
        self.substitution = _Progressions(self)
        self.compose_cache: dict[int, int] = {}
        self.prog_cache: dict[Formula, int] = {}
        # Matcher states: ("ev", event BDD), ("seq", node, k, item state),
        # ("all", item states with _DONE for completed ones).
        self.pstates: list[tuple[object, ...]] = [("done",)]
        self.pstate_id: dict[tuple[object, ...], int] = {}
        self.seq_nodes: list[tuple[tuple[Formula, ...], int]] = []  # (items, length)
        self.seq_node_id: dict[Formula, int] = {}
        self.init_cache: dict[Formula, int] = {}
        self.all_forms: dict[AllOf, Formula | None] = {}
        self.remap_memo: dict[tuple[object, ...], dict[int, int]] = {}
        self.remap_size = 0
        self.move_cache: dict[int, int] = {}
        self.var_pat: dict[int, int] = {}  # obligation variable -> matcher state
        self.pattern_obligation: dict[int, int] = {}  # matcher state -> its obligation's BDD
        self.pair_memo: dict[tuple[int, int], int] = {}
        self.all_split: dict[int, tuple[int, ...]] = {}
        self.alphabet = exclusive_letters(self.m, exclusive, self.prop_var)

    # -- obligations ------------------------------------------------------------
    def obligation(self, strong: bool, f: Formula) -> int:
        key = (strong, f)
        v = self.obligation_var.get(key)
        if v is None:
            v = _BASE - len(self.obligations)
            self.obligations.append(key)
            self.strong.append(strong)
            self.obligation_var[key] = v
            # The substitution is filled when first used: progressing f here
            # could need this very obligation.
        return self.m.var(v)

    def successor(self, state: int) -> int:
        """The transition function of ``state``: a BDD over props + obligations."""
        m = self.m
        if m._lo[state] == FALSE and m._hi[state] == TRUE:  # one obligation
            return self.substitution[m._var[state]]
        if len(self.compose_cache) > self.budget:
            self.compose_cache.clear()  # a cache only: bound its memory
        return m.compose(state, self.substitution, self.compose_cache)

    def accepts_at_end(self, state: int) -> bool:
        """Does ``state`` hold of the empty rest of the trace (every S false, W true)?"""
        m, strong = self.m, self.strong
        u = state
        while u > TRUE:
            u = m.low(u) if strong[_BASE - m.top(u)] else m.high(u)
        return u == TRUE

    # -- progression --------------------------------------------------------------
    def prog(self, f: Formula) -> int:
        """What ``f`` at the current position asks of the letter and of the rest."""
        cache = self.prog_cache
        hit = cache.get(f)
        if hit is not None:
            return hit
        stack = [f]
        while stack:
            g = stack[-1]
            if g in cache:
                stack.pop()
                continue
            if isinstance(g, And | Or):
                pending = [c for c in _flat(g) if c not in cache]
                if pending:
                    stack += pending
                    continue
            elif isinstance(g, AllOf) and (conj := self.all_form(g)) is not None:
                if conj not in cache:
                    stack.append(conj)
                    continue
                stack.pop()
                cache[g] = cache[conj]
                continue
            elif not isinstance(g, Seq | AllOf | Repeat | _Pattern):
                pending = [c for c in g.children() if c not in cache]
                if pending:
                    stack += pending
                    continue
            stack.pop()
            cache[g] = self._prog_node(g)
        return cache[f]

    def _prog_node(self, f: Formula) -> int:
        """``prog`` of one node whose children are already progressed."""
        m, p = self.m, self.prog_cache.__getitem__
        match f:
            case Atom(name):
                return m.var(self.prop_var[name])
            case TrueF():
                return TRUE
            case FalseF():
                return FALSE
            case Last():
                return self.obligation(_WEAK, FalseF())
            case Not(g):
                return m.not_(p(g))
            case And() | Or():
                # A chain of 36 conjuncts, combined as a balanced tree: each
                # BDD operation then meets operands of similar size.
                op = m.and_ if isinstance(f, And) else m.or_
                parts = [p(c) for c in _flat(f)]
                while len(parts) > 1:
                    parts = [op(parts[i], parts[i + 1]) if i + 1 < len(parts) else parts[i]
                             for i in range(0, len(parts), 2)]
                return parts[0]
            case Implies(a, b):
                return m.or_(m.not_(p(a)), p(b))
            case Iff(a, b):
                return m.iff(p(a), p(b))
            case Next(g):
                return self.obligation(_STRONG, g)
            case WeakNext(g):
                return self.obligation(_WEAK, g)
            case Eventually(Eventually()) | Always(Always()):
                return p(f.arg)  # F F g == F g, G G g == G g
            case Eventually(g):
                return m.or_(p(g), self.obligation(_STRONG, f))
            case Always(g):
                return m.and_(p(g), self.obligation(_WEAK, f))
            case Until(a, b):
                return m.or_(p(b), m.and_(p(a), self.obligation(_STRONG, f)))
            case Release(a, b):
                return m.and_(p(b), m.or_(p(a), self.obligation(_WEAK, f)))
            case WeakUntil(a, b):
                return m.or_(p(b), m.and_(p(a), self.obligation(_WEAK, f)))
            case Seq() | AllOf() | Repeat():
                return self.move(self.init(f))
            case _Pattern(state):
                return self.move(state)
        raise TypeError(f"not a formula: {f!r}")

    # -- the pattern matcher ---------------------------------------------------------
    def intern(self, key: tuple[object, ...]) -> int:
        s = self.pstate_id.get(key)
        if s is None:
            s = len(self.pstates)
            if s > self.max_states:
                raise StateLimitError(
                    f"the sequence patterns have more than max_states={self.max_states} "
                    f"matcher states", hint="raise max_states, or split the task")
            self.pstates.append(key)
            self.pstate_id[key] = s
        return s

    def pattern_var(self, s: int) -> int:
        """The BDD of the obligation "matcher state ``s`` completes, from the next position"."""
        u = self.pattern_obligation.get(s)
        if u is None:
            u = self.obligation(_STRONG, _Pattern(s))
            self.var_pat[self.m.top(u)] = s
            self.pattern_obligation[s] = u
        return u

    def all_form(self, f: AllOf) -> Formula | None:
        """``all(p1, ..., pn)`` used as a formula, as the conjunction it equals (memoised).

        A pattern used as a formula holds iff it completes somewhere, and
        ``all`` completes iff each item does (DESIGN 2.2), so in formula
        position ``all(p1, ..., pn) == P1 & ... & Pn`` with ``Pi = F pi`` for
        an event and the item itself for a nested pattern.  Each conjunct is
        then an obligation of its own, and a state a conjunction of them:
        the construction costs what ``F p1 & ... & F pn`` costs, with no
        matcher state per set of pending items.  (Inside ``seq`` the
        completion time matters and the matcher does the work.)  None when
        an item is neither an event nor a pattern, or ``all`` has no items:
        :meth:`init` then reports the mistake.
        """
        cache = self.all_forms
        if f in cache:
            return cache[f]
        parts: list[Formula] = []
        for item in f.items:
            if isinstance(item, Seq | AllOf | Repeat):
                parts.append(item)
            elif is_propositional(item):
                parts.append(Eventually(item))
            else:
                parts = []
                break
        conj: Formula | None = None
        for part in reversed(parts):
            conj = part if conj is None else And(part, conj)
        cache[f] = conj
        return conj

    def init(self, f: Formula) -> int:
        """The matcher state of pattern ``f`` just started (every item checked)."""
        cache = self.init_cache
        stack = [f]
        while stack:
            g = stack[-1]
            if g in cache:
                stack.pop()
                continue
            if isinstance(g, Repeat):
                if g.count < 1:
                    raise SpecValueError(f"`repeat` needs a count of at least 1, got {g.count}")
                items: tuple[Formula, ...] = (g.item,)
            elif isinstance(g, Seq | AllOf):
                if not g.items:
                    word = "seq" if isinstance(g, Seq) else "all"
                    raise SpecValueError(f"`{word}` needs at least one item")
                items = g.items
            else:
                if not is_propositional(g):
                    raise SpecValueError(
                        f"a pattern item must be an event (a propositional formula) or a "
                        f"nested seq/all/repeat, got `{g}`")
                stack.pop()
                cache[g] = self.intern(("ev", self.prog(g)))
                continue
            pending = [c for c in items if c not in cache]
            if pending:
                stack += pending
                continue
            stack.pop()
            if len(items) == 1 and (not isinstance(g, Repeat) or g.count == 1):
                cache[g] = cache[items[0]]  # seq(p) == all(p) == repeat(1, p) == p
            elif isinstance(g, AllOf):
                cache[g] = self.intern(("all", tuple(cache[c] for c in items)))
            else:
                node = self.seq_node_id.get(g)
                if node is None:
                    node = len(self.seq_nodes)
                    length = g.count if isinstance(g, Repeat) else len(items)
                    self.seq_nodes.append((items, length))
                    self.seq_node_id[g] = node
                cache[g] = self.intern(("seq", node, 0, cache[items[0]]))
        return cache[f]

    def move(self, s: int) -> int:
        """The move of matcher state ``s`` on the current letter, as a BDD.

        Over the propositions (restricted to the alphabet) with, at the
        leaves, ``TRUE`` (completed here) or the obligation of the next
        matcher state.
        """
        cache = self.move_cache
        stack = [s]
        while stack:
            t = stack[-1]
            if t in cache:
                stack.pop()
                continue
            key = self.pstates[t]
            if key[0] == "seq":
                deps: Sequence[int] = (key[3],)  # type: ignore[assignment]
            elif key[0] == "all":
                # The items first: the split orders them by their moves.
                items = [p for p in key[1] if p != _DONE]  # type: ignore[attr-defined]
                deps = items if any(p not in cache for p in items) else self.split(t)
            else:
                deps = ()
            pending = [d for d in deps if d != _DONE and d not in cache]
            if pending:
                stack += pending
                continue
            stack.pop()
            cache[t] = self._move_node(t, key)
        return cache[s]

    def _move_node(self, s: int, key: tuple[object, ...]) -> int:
        m = self.m
        if key[0] == "ev":
            # Complete here if the event holds, else keep waiting.
            event = key[1]
            assert isinstance(event, int)
            return m.ite(event, self.alphabet, m.and_(self.alphabet, self.pattern_var(s)))
        if key[0] == "seq":
            _, node, k, cur = key
            assert isinstance(node, int) and isinstance(k, int) and isinstance(cur, int)
            items, length = self.seq_nodes[node]
            if k + 1 < length:
                nxt = self.init(items[min(k + 1, len(items) - 1)])
                done = self.pattern_var(self.intern(("seq", node, k + 1, nxt)))
            else:
                done = TRUE
            return self._remap(self.move_cache[cur], ("seq", node, k), done,
                               lambda t: self.pattern_var(self.intern(("seq", node, k, t))))
        parts = key[1]
        assert isinstance(parts, tuple)
        split = self.all_split[s]
        if len(split) == 1:
            (i,) = [i for i, p in enumerate(parts) if p != _DONE]
            return self._remap(self.move_cache[split[0]], ("all", len(parts), i), TRUE,
                               lambda t: self.pattern_var(
                self.intern(("all", (*parts[:i], t, *parts[i + 1:])))))
        return self._pair(self.move_cache[split[0]], self.move_cache[split[1]])

    def split(self, s: int) -> tuple[int, ...]:
        """What the move of ``all`` state ``s`` is made from (memoised).

        With one pending item, that item's state; else two ``all`` states,
        each with half of the pending items (the others done).  The move of
        ``s`` is then the two halves' moves read in parallel, and states that
        agree on a half share that half's move: each state costs one product
        of two diagrams, not a product of all its items.
        """
        hit = self.all_split.get(s)
        if hit is not None:
            return hit
        parts = self.pstates[s][1]
        assert isinstance(parts, tuple)
        pending = [i for i, p in enumerate(parts) if p != _DONE]
        if len(pending) == 1:
            hit = (parts[pending[0]],)
        else:
            # Halves by the first proposition each item reads: the product
            # of two halves over separate propositions is no bigger than
            # its result.
            var, moves = self.m._var, self.move_cache
            pending.sort(key=lambda i: (var[moves[parts[i]]], i))
            first = set(pending[:len(pending) // 2])
            hit = (self.intern(("all", tuple([p if i in first else _DONE
                                              for i, p in enumerate(parts)]))),
                   self.intern(("all", tuple([_DONE if i in first else p
                                              for i, p in enumerate(parts)]))))
        self.all_split[s] = hit
        return hit

    def _remap(self, u: int, context: tuple[object, ...], done: int, wait: object) -> int:
        """The move ``u`` with leaf TRUE -> ``done`` and leaf "state t" -> ``wait(t)``.

        ``wait`` and ``done`` depend on ``context`` only (the ``seq`` node and
        the index of its running item, or the place of the one pending item
        of an ``all``), so the remapped nodes are memoised per context,
        across states: the states of ``seq(all(p1, ..., pn), q)`` share the
        nodes of their inner moves, and each node is remapped once.
        """
        m, n_props, var_pat = self.m, self.n_props, self.var_pat
        memo = self.remap_memo.get(context)
        if memo is None:
            if self.remap_size > self.budget:
                self.remap_memo.clear()  # caches only: bound their memory
                self.remap_size = 0
            memo = self.remap_memo[context] = {FALSE: FALSE, TRUE: done}
        before = len(memo)
        stack = [u]
        while stack:
            n = stack[-1]
            if n in memo:
                stack.pop()
                continue
            v = m.top(n)
            if v >= n_props:
                memo[n] = wait(var_pat[v])  # type: ignore[operator]
                stack.pop()
                continue
            lo, hi = m.low(n), m.high(n)
            pending = [c for c in (lo, hi) if c not in memo]
            if pending:
                stack += pending
                continue
            stack.pop()
            memo[n] = m.mk(v, memo[lo], memo[hi])
        self.remap_size += len(memo) - before
        return memo[u]

    def _pair(self, u: int, v: int) -> int:
        """Two halves' moves read in parallel: an ``all`` state's move.

        Leaves are ``TRUE`` (that half completed) or the obligation of the
        half's next state; a pair of leaves becomes the ``all`` state with
        both halves' items.  Memoised on the pair of nodes, across states.
        """
        m, n_props, memo = self.m, self.n_props, self.pair_memo
        var, lo, hi, mk = m._var, m._lo, m._hi, m.mk
        if len(memo) > self.budget:
            memo.clear()  # a cache only: bound its memory
        stack = [(u, v)]
        while stack:
            key = stack[-1]
            if key in memo:
                stack.pop()
                continue
            a, b = key
            va, vb = var[a], var[b]
            if a == FALSE or b == FALSE:
                memo[key] = FALSE
            elif a == TRUE or b == TRUE:
                memo[key] = b if a == TRUE else a  # that half is done: the other's move
            elif va >= n_props and vb >= n_props:
                memo[key] = self._pair_leaf(a, b)
            else:
                x = va if va < vb else vb
                a0, a1 = (lo[a], hi[a]) if va == x else (a, a)
                b0, b1 = (lo[b], hi[b]) if vb == x else (b, b)
                r0, r1 = memo.get((a0, b0)), memo.get((a1, b1))
                if r0 is None or r1 is None:
                    if r1 is None:
                        stack.append((a1, b1))
                    if r0 is None:
                        stack.append((a0, b0))
                    continue
                memo[key] = mk(x, r0, r1)
            stack.pop()
        return memo[(u, v)]

    def _pair_leaf(self, a: int, b: int) -> int:
        """Both halves decided: TRUE, or the obligation of the joined ``all`` state."""
        if a == TRUE:
            return b
        if b == TRUE:
            return a
        var_pat, var, pstates = self.var_pat, self.m._var, self.pstates
        left, right = pstates[var_pat[var[a]]][1], pstates[var_pat[var[b]]][1]
        assert isinstance(left, tuple) and isinstance(right, tuple)
        parts = tuple([x if x != _DONE else y for x, y in zip(left, right, strict=True)])
        return self.pattern_var(self.intern(("all", parts)))

    # -- the automaton -----------------------------------------------------------
    def number_obligations(self, formula: Formula) -> None:
        """Create the formula's own obligations, outermost first (breadth-first).

        Later obligations sit closer to the propositions in every BDD.  An
        obligation that persists in every state (the ``W(G ...)`` of an
        invariant) then lies below those that change from state to state
        (the ``S(a)`` of an ``X a`` under that ``G``), so that all states
        share one copy of it.  Matcher states' obligations come later still,
        as the construction meets them.
        """
        seen: set[Formula] = set()
        level = [formula]
        while level:
            below: list[Formula] = []
            for f in level:
                if f in seen:
                    continue
                seen.add(f)
                match f:
                    case Next(g):
                        self.obligation(_STRONG, g)
                    case WeakNext(g):
                        self.obligation(_WEAK, g)
                    case Last():
                        self.obligation(_WEAK, FalseF())
                    case Eventually(Eventually()) | Always(Always()):
                        pass
                    case Eventually() | Until():
                        self.obligation(_STRONG, f)
                    case Always() | Release() | WeakUntil():
                        self.obligation(_WEAK, f)
                    case AllOf() if (conj := self.all_form(f)) is not None:
                        below.append(conj)
                        continue
                    case Seq() | AllOf() | Repeat():
                        continue  # items are events or patterns: no obligations of their own
                below += f.children()
            level = below

    def start(self, formula: Formula) -> int:
        """The initial state: ``S(formula)``, with ``S`` pushed through ``&`` and ``|``.

        ``S(f & g) == S(f) & S(g)`` and ``S(f | g) == S(f) | S(g)``, and a
        pattern is its matcher's obligation: written so, the initial state
        is the same function as any later state with the same language (the
        state after reading a letter that changes nothing, in ``F a & F b``),
        and the two are one state before minimisation.
        """
        m = self.m
        # (The formula's own obligations are numbered already, and each one's
        # progression is computed when a state first needs it: the top-level
        # conjunction itself is never progressed.)
        done: dict[Formula, int] = {}
        stack = [formula]
        while stack:
            g = stack[-1]
            if g in done:
                stack.pop()
                continue
            if isinstance(g, And | Or):
                parts = _flat(g)
                pending = [c for c in parts if c not in done]
                if pending:
                    stack += pending
                    continue
                op = m.and_ if isinstance(g, And) else m.or_
                vals = [done[c] for c in parts]
                while len(vals) > 1:
                    vals = [op(vals[i], vals[i + 1]) if i + 1 < len(vals) else vals[i]
                            for i in range(0, len(vals), 2)]
                done[g] = vals[0]
            elif isinstance(g, AllOf) and (conj := self.all_form(g)) is not None:
                if conj not in done:
                    stack.append(conj)
                    continue
                done[g] = done[conj]
            elif isinstance(g, Seq | AllOf | Repeat):
                done[g] = self.pattern_var(self.init(g))
            else:
                done[g] = self.obligation(_STRONG, g)
            stack.pop()
        return done[formula]

    def build(self, formula: Formula) -> DFA:
        m = self.m
        n_props, max_states = self.n_props, self.max_states
        var, lo, hi = m._var, m._lo, m._hi
        self.number_obligations(formula)
        initial = self.start(formula)
        index: dict[int, int] = {initial: 0}
        order = [initial]
        builder = DiagramBuilder()
        make = builder.node
        memo: dict[tuple[int, int], int] = {}

        def state_id(u: int) -> int:
            q = index.get(u)
            if q is None:
                if len(order) >= max_states:
                    raise StateLimitError(
                        f"the DFA has more than max_states={max_states} states before "
                        f"minimisation", hint="raise max_states, or split the task")
                q = len(order)
                index[u] = q
                order.append(u)
            return q

        def letters(t: int) -> int:
            """Diagram of the letter part of ``t`` restricted to the alphabet."""
            top = (t, self.alphabet)
            stack = [top]
            while stack:
                key = stack[-1]
                if key in memo:
                    stack.pop()
                    continue
                t, a = key
                if a == FALSE:
                    memo[key] = INVALID
                    stack.pop()
                    continue
                vt = var[t]
                if vt >= n_props and a == TRUE:
                    memo[key] = leaf(state_id(t))
                    stack.pop()
                    continue
                va = var[a]
                v = vt if vt < va else va
                t0, t1 = (lo[t], hi[t]) if vt == v else (t, t)
                a0, a1 = (lo[a], hi[a]) if va == v else (a, a)
                k0, k1 = (t0, a0), (t1, a1)
                r0, r1 = memo.get(k0), memo.get(k1)
                if r0 is None or r1 is None:
                    if r1 is None:
                        stack.append(k1)
                    if r0 is None:
                        stack.append(k0)
                    continue
                stack.pop()
                memo[key] = make(v, r0, r1)
                if len(builder) > self.budget:
                    m._full()
            return memo[top]

        full: dict[int, int] = {}
        fresh = builder.fresh

        def all_letters(t: int) -> int:
            """``letters(t)`` when every letter is in the alphabet (no exclusive groups).

            The diagram is the BDD's letter part itself: distinct BDD nodes are
            distinct functions, and so are their diagrams (states are numbered
            one to one), so nodes are appended without a hash-consing look-up.
            """
            stack = [t]
            while stack:
                u = stack[-1]
                if u in full:
                    stack.pop()
                    continue
                v = var[u]
                if v >= n_props:
                    full[u] = leaf(state_id(u))
                    stack.pop()
                    continue
                u0, u1 = lo[u], hi[u]
                r0, r1 = full.get(u0), full.get(u1)
                if r0 is None or r1 is None:
                    if r1 is None:
                        stack.append(u1)
                    if r0 is None:
                        stack.append(u0)
                    continue
                stack.pop()
                full[u] = r = fresh(v, r0, r1)
                if r > self.budget:
                    m._full()
            return full[t]

        diagram = all_letters if self.alphabet == TRUE else letters
        roots: list[int] = []
        q = 0
        while q < len(order):
            roots.append(diagram(self.successor(order[q])))
            q += 1
        accepting = frozenset(i for i, u in enumerate(order) if self.accepts_at_end(u))
        # The initial state is made of S obligations only: never accepting.
        # The states were numbered and their diagrams built in the canonical order.
        nodes, new_roots, new_accepting = minimise(builder.nodes(), roots, accepting,
                                                   canonical=True)
        return DFA(self.props, new_accepting, nodes, new_roots, self.exclusive_groups)


def compile(
    text_or_formula: str | Formula,
    props: Iterable[str] | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    *,
    exclusive: Iterable[Iterable[str]] = (),
    name: str | None = None,
) -> DFA:
    """Compile an LTLf formula (text or AST) to its minimal complete DFA.

    ``props`` is the alphabet (default: the formula's atoms, sorted); it must
    contain every atom of the formula.  ``exclusive`` lists groups of
    propositions of which at most one holds in any letter; the alphabet
    shrinks accordingly.  Raises :class:`StateLimitError` rather than run out
    of memory when the construction passes ``max_states`` states (or the
    node budget of :func:`node_budget`).

    >>> dfa = compile("F(a & X b)")
    >>> dfa.states, dfa.accepts([{"a"}, {"b"}]), dfa.accepts([{"b"}, {"a"}])
    (3, True, False)
    >>> compile("all(a, b, c, d)").states
    16
    """
    formula = parse(text_or_formula) if isinstance(text_or_formula, str) else text_or_formula
    used = atoms(formula)
    alphabet = sorted(set(props) if props is not None else used)
    missing = sorted(used - set(alphabet))
    if missing:
        raise SpecNameError(
            f"the formula uses {', '.join(f'`{p}`' for p in missing)}, "
            f"which {'is' if len(missing) == 1 else 'are'} not among the propositions "
            f"{', '.join(alphabet) or '(none)'}",
            hint="declare them, or pass props=None to use the formula's atoms")
    groups = tuple(frozenset(g) for g in exclusive)
    for g in groups:
        unknown = sorted(g - set(alphabet))
        if unknown:
            raise SpecNameError(f"exclusive group names unknown propositions: {', '.join(unknown)}")
    if max_states < 1:
        raise SpecValueError(f"max_states must be at least 1, got {max_states}")
    dfa = _Compiler(alphabet, groups, max_states).build(formula)
    return dfa.renamed(name) if name is not None else dfa
