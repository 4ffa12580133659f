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

The sequence sugar gets its own progression (a pattern is a small
nondeterministic matcher whose residuals become ``S`` obligations), so
``seq``/``all``/``repeat`` compile directly, without an exponential
expansion into plain LTLf.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from rlaf_spec.bdd import BDD, FALSE, TRUE, exclusive_letters
from rlaf_spec.dfa import DFA, DiagramBuilder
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

__all__ = ["compile", "DEFAULT_MAX_STATES"]

DEFAULT_MAX_STATES = 100_000

_STRONG, _WEAK = True, False


# -- patterns -----------------------------------------------------------------
# A pattern state says how far a seq/all/repeat match has got.  Plain tuples
# keep them hashable and cheap:  ("ev", f) waits for the event f;
# ("seq", items, k, cur) is at item k, whose own state is cur;
# ("all", parts) holds each part's state, or None once that part completed.
_DONE = ("done",)
PatState = tuple


@dataclass(frozen=True, slots=True)
class _Pattern(Formula):
    """Internal formula node: "the pattern in this state completes somewhere"."""

    state: PatState


def _initial_pattern(f: Formula) -> PatState:
    if isinstance(f, Repeat):
        if f.count < 1:
            raise SpecValueError(f"`repeat` needs a count of at least 1, got {f.count}")
        f = f.expanded
    if isinstance(f, Seq):
        if not f.items:
            raise SpecValueError("`seq` needs at least one item")
        return ("seq", f.items, 0, _initial_pattern(f.items[0]))
    if isinstance(f, AllOf):
        if not f.items:
            raise SpecValueError("`all` needs at least one item")
        return ("all", tuple(_initial_pattern(i) for i in f.items))
    if not is_propositional(f):
        raise SpecValueError(
            f"a pattern item must be an event (a propositional formula) or a nested "
            f"seq/all/repeat, got `{f}`")
    return ("ev", f)


class _Compiler:
    def __init__(self, props: Sequence[str], exclusive: tuple[frozenset[str], ...]) -> None:
        self.props = tuple(props)
        self.exclusive_groups = exclusive
        self.m = BDD()
        self.prop_var = {p: i for i, p in enumerate(self.props)}
        self.n_props = len(self.props)
        # Obligations: variable n_props + k is obligation k = (strength, formula).
        self.obligations: list[tuple[bool, Formula]] = []
        self.obligation_var: dict[tuple[bool, Formula], int] = {}
        self.substitution: dict[int, int] = {}
        self.compose_cache: dict[int, int] = {}
        self.prog_cache: dict[Formula, int] = {}
        self.deriv_cache: dict[PatState, list[tuple[int, PatState]]] = {}
        self.event_cache: dict[Formula, int] = {}
        self.alphabet = exclusive_letters(self.m, exclusive, self.prop_var)

    # -- letters --------------------------------------------------------------

    # -- obligations ------------------------------------------------------------
    def obligation(self, strong: bool, f: Formula) -> int:
        key = (strong, f)
        v = self.obligation_var.get(key)
        if v is None:
            v = self.n_props + len(self.obligations)
            self.obligations.append(key)
            self.obligation_var[key] = v
            # The substitution is filled lazily in successor(): progressing f
            # here could recurse into this very obligation.
        return self.m.var(v)

    def successor(self, state: int) -> int:
        """The transition function of ``state``: a BDD over props + obligations."""
        todo = [v for v in self.m.support(state) if v not in self.substitution]
        while todo:
            v = todo.pop()
            if v in self.substitution:
                continue
            _, f = self.obligations[v - self.n_props]
            self.substitution[v] = self.prog(f)
        return self.m.compose(state, self.substitution, self.compose_cache)

    def accepts_at_end(self, state: int) -> bool:
        """Does ``state`` hold of the empty rest of the trace?"""
        assignment = {self.n_props + k: not strong
                      for k, (strong, _) in enumerate(self.obligations)}
        return self.m.evaluate(state, assignment)

    # -- progression --------------------------------------------------------------
    def prog(self, f: Formula) -> int:
        """What ``f`` at the current position asks of the letter and of the rest."""
        r = self.prog_cache.get(f)
        if r is None:
            r = self._prog(f)
            self.prog_cache[f] = r
        return r

    def _prog(self, f: Formula) -> int:
        m, p = self.m, self.prog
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
            case And(a, b):
                return m.and_(p(a), p(b))
            case Or(a, b):
                return m.or_(p(a), p(b))
            case Implies(a, b):
                return m.or_(m.not_(p(a)), p(b))
            case Iff(a, b):
                return m.iff(p(a), p(b))
            case Next(g):
                return self.obligation(_STRONG, g)
            case WeakNext(g):
                return self.obligation(_WEAK, g)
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
                return self.prog(_Pattern(_initial_pattern(f)))
            case _Pattern(state):
                out = FALSE
                for cond, nxt in self.derive(state):
                    rest = TRUE if nxt is _DONE else self.obligation(_STRONG, _Pattern(nxt))
                    out = m.or_(out, m.and_(cond, rest))
                return out
        raise TypeError(f"not a formula: {f!r}")

    def event(self, f: Formula) -> int:
        r = self.event_cache.get(f)
        if r is None:
            r = self.prog(f)  # propositional: a BDD over props only
            self.event_cache[f] = r
        return r

    def derive(self, s: PatState) -> list[tuple[int, PatState]]:
        """The moves of a pattern on the current letter: (condition, next state).

        ``_DONE`` as next state means the pattern completes at this position;
        any other state is where the match stands at the next position.  Moves
        are alternatives (the matcher is nondeterministic).
        """
        hit = self.deriv_cache.get(s)
        if hit is not None:
            return hit
        m = self.m
        moves: list[tuple[int, PatState]]
        if s[0] == "ev":
            # Complete here if the event holds, or keep waiting for a later one.
            moves = [(self.event(s[1]), _DONE), (TRUE, s)]
        elif s[0] == "seq":
            _, items, k, cur = s
            moves = []
            for cond, nxt in self.derive(cur):
                if nxt is not _DONE:
                    moves.append((cond, ("seq", items, k, nxt)))
                elif k + 1 < len(items):
                    # The next item starts strictly later: at the next position.
                    moves.append((cond, ("seq", items, k + 1, _initial_pattern(items[k + 1]))))
                else:
                    moves.append((cond, _DONE))
        else:
            parts: tuple[PatState | None, ...] = s[1]
            combos: list[tuple[int, tuple[PatState | None, ...]]] = [(TRUE, ())]
            for part in parts:
                options = [(TRUE, None)] if part is None else [
                    (c, None if n is _DONE else n) for c, n in self.derive(part)]
                combos = [(m.and_(c0, c1), acc + (n,))
                          for c0, acc in combos for c1, n in options
                          if m.and_(c0, c1) != FALSE]
            moves = [(c, _DONE if all(n is None for n in ns) else ("all", ns))
                     for c, ns in combos]
        self.deriv_cache[s] = moves
        return moves

    # -- the automaton -----------------------------------------------------------
    def build(self, formula: Formula, max_states: int) -> DFA:
        m = self.m
        n_props = self.n_props
        initial = self.obligation(_STRONG, formula)
        index: dict[int, int] = {initial: 0}
        order = [initial]
        builder = DiagramBuilder()
        roots: list[int] = []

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

        def letters(t: int, allowed: int, memo: dict[tuple[int, int], int]) -> int:
            """Diagram of the letter part of ``t`` restricted to ``allowed``."""
            if allowed == FALSE:
                return builder.INVALID
            key = (t, allowed)
            hit = memo.get(key)
            if hit is not None:
                return hit
            vt = m.top(t)
            if vt >= n_props and allowed == TRUE:
                r = builder.leaf(state_id(t))
            else:
                v = min(vt, m.top(allowed))
                t0, t1 = (m.low(t), m.high(t)) if vt == v else (t, t)
                a0, a1 = ((m.low(allowed), m.high(allowed)) if m.top(allowed) == v
                          else (allowed, allowed))
                r = builder.node(v, letters(t0, a0, memo), letters(t1, a1, memo))
            memo[key] = r
            return r

        memo: dict[tuple[int, int], int] = {}
        q = 0
        while q < len(order):
            roots.append(letters(self.successor(order[q]), self.alphabet, memo))
            q += 1
        accepting = frozenset(i for i, u in enumerate(order) if self.accepts_at_end(u))
        # The initial state is the obligation S(formula): never accepting.
        return minimise(self.props, builder.nodes(), roots, accepting,
                        exclusive=self.exclusive_groups)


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
    of memory when the construction passes ``max_states`` states.

    >>> dfa = compile("F(a & X b)")
    >>> dfa.states, dfa.accepts([{"a"}, {"b"}]), dfa.accepts([{"b"}, {"a"}])
    (3, True, False)
    """
    if isinstance(text_or_formula, str):
        from rlaf_spec.parser import parse

        formula = parse(text_or_formula)
    else:
        formula = text_or_formula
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
    dfa = _Compiler(alphabet, groups).build(formula, max_states)
    return dfa.renamed(name) if name is not None else dfa
