"""A small reduced ordered BDD package, the compiler's symbolic workhorse.

Nodes are integers: ``0`` is false, ``1`` is true, every other node is a
hash-consed triple ``(var, lo, hi)`` with ``var`` smaller (closer to the root)
than the variables below it.  Variables are plain integers; the caller picks
the order.  Because nodes are shared and reduced, two BDDs of the same
manager are equal functions iff they are the same integer.

The compiler orders the atomic propositions first and its "obligation"
variables after them, so every BDD splits into a decision over letters on
top and residual functions of obligations below: exactly a symbolic
transition function.

Every operation runs on an explicit stack, never on Python's call stack, so a
BDD thousands of variables deep costs memory, not a ``RecursionError``; and
a manager holds at most ``max_nodes`` nodes, past which it raises
:class:`~rlaf_spec.errors.StateLimitError` instead of filling the memory.

>>> m = BDD()
>>> a, b = m.var(0), m.var(1)
>>> m.and_(a, m.not_(b)) == m.not_(m.or_(m.not_(a), b))
True
>>> m.isop(m.or_(a, b), m.or_(a, b))
[((0, True),), ((1, True),)]
"""

from __future__ import annotations

from collections.abc import Generator, Iterable, Mapping, Sequence
from typing import Any

from rlaf_spec.errors import StateLimitError

__all__ = ["BDD", "FALSE", "TRUE", "Cube", "DEFAULT_MAX_NODES", "exclusive_letters"]

FALSE = 0
TRUE = 1
_TERMINAL_VAR = 1 << 62  # sorts below every real variable

#: Default node budget of a manager: about 400 MB of tables at most.
DEFAULT_MAX_NODES = 2_000_000

Cube = tuple[tuple[int, bool], ...]
_IsopResult = tuple[list[Cube], int]


class BDD:
    """A manager owning the unique table and the operation caches."""

    def __init__(self, max_nodes: int = DEFAULT_MAX_NODES) -> None:
        self.max_nodes = max_nodes
        # Operation caches are only caches: past this size each is emptied,
        # which bounds their memory whatever the work.
        self.max_cache = max_nodes
        self._var: list[int] = [_TERMINAL_VAR, _TERMINAL_VAR]
        self._lo: list[int] = [0, 1]
        self._hi: list[int] = [0, 1]
        self._unique: dict[tuple[int, int, int], int] = {}
        self._and: dict[tuple[int, int], int] = {}
        self._or: dict[tuple[int, int], int] = {}
        self._not: dict[int, int] = {0: 1, 1: 0}
        self._diff: dict[tuple[int, int], int] = {}
        self._ite: dict[tuple[int, int, int], int] = {}
        self._isop: dict[tuple[int, int], _IsopResult] = {}

    def __len__(self) -> int:
        return len(self._var)

    # -- structure --------------------------------------------------------
    def mk(self, var: int, lo: int, hi: int) -> int:
        """The node ``if var then hi else lo``, reduced and shared."""
        if lo == hi:
            return lo
        key = (var, lo, hi)
        node = self._unique.get(key)
        if node is None:
            node = len(self._var)
            if node >= self.max_nodes:
                self._full()
            self._var.append(var)
            self._lo.append(lo)
            self._hi.append(hi)
            self._unique[key] = node
        return node

    def _full(self) -> None:
        raise StateLimitError(
            f"the construction needs more than {self.max_nodes:,} decision-diagram nodes",
            hint="the automaton blows up: raise max_states (the node budget grows with it), "
                 "or split the task")

    def var(self, v: int) -> int:
        """The function that is true exactly when variable ``v`` is."""
        return self.mk(v, FALSE, TRUE)

    def top(self, u: int) -> int:
        """The variable at the root of ``u`` (a huge number for terminals)."""
        return self._var[u]

    def low(self, u: int) -> int:
        return self._lo[u]

    def high(self, u: int) -> int:
        return self._hi[u]

    # -- boolean operations ----------------------------------------------
    def not_(self, u: int) -> int:
        r = self._not.get(u)
        if r is not None:
            return r
        cache = self._not
        var, lo, hi, mk = self._var, self._lo, self._hi, self.mk
        stack = [u]
        while stack:
            n = stack[-1]
            if n in cache:
                stack.pop()
                continue
            a, b = lo[n], hi[n]
            ra, rb = cache.get(a), cache.get(b)
            if ra is None or rb is None:
                if rb is None:
                    stack.append(b)
                if ra is None:
                    stack.append(a)
                continue
            stack.pop()
            r = mk(var[n], ra, rb)
            if len(cache) > self.max_cache:
                cache.clear()
            cache[n] = r
            cache[r] = n
        return cache[u]

    def and_(self, u: int, v: int) -> int:
        # Terminal cases and cache hits first: most calls end here.
        if u == v or v == TRUE:
            return u
        if u == FALSE or v == FALSE:
            return FALSE
        if u == TRUE:
            return v
        r = self._and.get((u, v) if u < v else (v, u))
        return r if r is not None else self._apply(u, v, True)

    def or_(self, u: int, v: int) -> int:
        if u == v or v == FALSE:
            return u
        if u == TRUE or v == TRUE:
            return TRUE
        if u == FALSE:
            return v
        r = self._or.get((u, v) if u < v else (v, u))
        return r if r is not None else self._apply(u, v, False)

    def _apply(self, u: int, v: int, conj: bool) -> int:
        """``u & v`` (``conj``) or ``u | v``: Shannon expansion on an explicit stack."""
        # The absorbing and neutral terminals of the operation.
        zero, one = (FALSE, TRUE) if conj else (TRUE, FALSE)
        cache = self._and if conj else self._or
        var, lo, hi, mk = self._var, self._lo, self._hi, self.mk
        results: list[int] = []
        # Entries: (a, b) to expand, or [x, key] to combine the two results on top.
        stack: list[Any] = [(u, v)]
        while stack:
            item = stack.pop()
            if type(item) is tuple:
                a, b = item
                if a == b or b == one:
                    results.append(a)
                    continue
                if a == zero or b == zero:
                    results.append(zero)
                    continue
                if a == one:
                    results.append(b)
                    continue
                if a > b:
                    a, b = b, a
                key = (a, b)
                r = cache.get(key)
                if r is not None:
                    results.append(r)
                    continue
                va, vb = var[a], var[b]
                if va == vb:
                    stack += ([va, key], (hi[a], hi[b]), (lo[a], lo[b]))
                elif va < vb:
                    stack += ([va, key], (hi[a], b), (lo[a], b))
                else:
                    stack += ([vb, key], (a, hi[b]), (a, lo[b]))
            else:
                x, key = item
                h = results.pop()
                r = mk(x, results.pop(), h)
                cache[key] = r
                if len(cache) > self.max_cache:
                    cache.clear()
                results.append(r)
        return results[0]

    def diff(self, u: int, v: int) -> int:
        """``u & !v``, without building ``!v``."""
        if v == TRUE or u in (FALSE, v):
            return FALSE
        if v == FALSE:
            return u
        if u == TRUE:
            return self.not_(v)
        cache = self._diff
        key = (u, v)
        r = cache.get(key)
        if r is not None:
            return r
        var, lo, hi, mk = self._var, self._lo, self._hi, self.mk
        results: list[int] = []
        stack: list[Any] = [key]
        while stack:
            item = stack.pop()
            if type(item) is tuple:
                a, b = item
                if b == TRUE or a in (FALSE, b):
                    results.append(FALSE)
                    continue
                if b == FALSE:
                    results.append(a)
                    continue
                if a == TRUE:
                    results.append(self.not_(b))
                    continue
                r = cache.get(item)
                if r is not None:
                    results.append(r)
                    continue
                va, vb = var[a], var[b]
                if va == vb:
                    stack += ([va, item], (hi[a], hi[b]), (lo[a], lo[b]))
                elif va < vb:
                    stack += ([va, item], (hi[a], b), (lo[a], b))
                else:
                    stack += ([vb, item], (a, hi[b]), (a, lo[b]))
            else:
                x, k = item
                h = results.pop()
                r = mk(x, results.pop(), h)
                cache[k] = r
                if len(cache) > self.max_cache:
                    cache.clear()
                results.append(r)
        return results[0]

    def iff(self, u: int, v: int) -> int:
        return self.ite(u, v, self.not_(v))

    def ite(self, f: int, g: int, h: int) -> int:
        """``if f then g else h``."""
        var, lo, hi, mk, cache = self._var, self._lo, self._hi, self.mk, self._ite
        results: list[int] = []
        stack: list[Any] = [(f, g, h)]
        while stack:
            item = stack.pop()
            if type(item) is not tuple:
                x, key = item
                r1 = results.pop()
                r = mk(x, results.pop(), r1)
                cache[key] = r
                if len(cache) > self.max_cache:
                    cache.clear()
                results.append(r)
                continue
            a, b, c = item
            t = self._ite_terminal(a, b, c)
            if t is None:
                t = cache.get(item)
            if t is not None:
                results.append(t)
                continue
            x = min(var[a], var[b], var[c])
            f0, f1 = (lo[a], hi[a]) if var[a] == x else (a, a)
            g0, g1 = (lo[b], hi[b]) if var[b] == x else (b, b)
            h0, h1 = (lo[c], hi[c]) if var[c] == x else (c, c)
            stack += ([x, item], (f1, g1, h1), (f0, g0, h0))
        return results[0]

    def _ite_terminal(self, f: int, g: int, h: int) -> int | None:
        if f == TRUE or g == h:
            return g
        if f == FALSE:
            return h
        if g == TRUE:
            return f if h == FALSE else self.or_(f, h)
        if g == FALSE:
            return self.and_(self.not_(f), h)
        if h == FALSE:
            return self.and_(f, g)
        if h == TRUE:
            return self.or_(self.not_(f), g)
        return None

    # -- composition and evaluation --------------------------------------
    def compose(self, u: int, sub: Mapping[int, int], cache: dict[int, int]) -> int:
        """Replace every variable ``v`` of ``u`` by the BDD ``sub[v]``.

        ``cache`` memoises results; the caller keeps one per substitution
        (the compiler's substitution never changes, so one cache serves all).
        """
        cache[FALSE], cache[TRUE] = FALSE, TRUE
        var, lo, hi = self._var, self._lo, self._hi
        stack = [u]
        while stack:
            n = stack[-1]
            if n in cache:
                stack.pop()
                continue
            a, b = lo[n], hi[n]
            ra, rb = cache.get(a), cache.get(b)
            if ra is None or rb is None:
                if rb is None:
                    stack.append(b)
                if ra is None:
                    stack.append(a)
                continue
            stack.pop()
            cache[n] = self.ite(sub[var[n]], rb, ra)
        return cache[u]

    def evaluate(self, u: int, assignment: Mapping[int, bool]) -> bool:
        """The value of ``u`` under ``assignment`` (every variable on the path must be set)."""
        while u > TRUE:
            u = self._hi[u] if assignment[self._var[u]] else self._lo[u]
        return u == TRUE

    def support(self, u: int) -> set[int]:
        """The variables ``u`` depends on."""
        seen: set[int] = set()
        out: set[int] = set()
        stack = [u]
        while stack:
            n = stack.pop()
            if n <= TRUE or n in seen:
                continue
            seen.add(n)
            out.add(self._var[n])
            stack.append(self._lo[n])
            stack.append(self._hi[n])
        return out

    # -- covers -------------------------------------------------------------
    def isop(self, lower: int, upper: int) -> list[Cube]:
        """An irredundant sum of products ``c`` with ``lower <= c <= upper``.

        Minato-Morreale: the cover is made of prime implicants of ``upper``
        and none can be dropped.  With ``upper`` larger than ``lower`` the
        difference is a don't-care set (letters that cannot occur).
        """
        # The recursive algorithm, written as generators that yield their
        # sub-problems to this driver: the call stack stays flat.
        value = self._isop_leaf(lower, upper)
        if value is not None:
            return value[0]
        stack = [self._isop_step(lower, upper)]
        sent: _IsopResult | None = None
        while stack:
            try:
                lo_f, up_f = stack[-1].send(sent)  # type: ignore[arg-type]  # None starts it
            except StopIteration as done:
                stack.pop()
                sent = done.value
                continue
            sent = self._isop_leaf(lo_f, up_f)
            if sent is None:
                stack.append(self._isop_step(lo_f, up_f))
        assert sent is not None
        return sent[0]

    def _isop_leaf(self, lo_f: int, up_f: int) -> _IsopResult | None:
        if lo_f == FALSE:
            return [], FALSE
        if up_f == TRUE:
            return [()], TRUE
        return self._isop.get((lo_f, up_f))

    def _isop_step(self, lo_f: int, up_f: int
                   ) -> Generator[tuple[int, int], _IsopResult, _IsopResult]:
        x = min(self._var[lo_f], self._var[up_f])
        l0, l1 = self._cofactors(lo_f, x)
        u0, u1 = self._cofactors(up_f, x)
        c0, f0 = yield (self.diff(l0, u1), u0)
        c1, f1 = yield (self.diff(l1, u0), u1)
        l_star = self.or_(self.diff(l0, f0), self.diff(l1, f1))
        cs, fs = yield (l_star, self.and_(u0, u1))
        neg, pos = ((x, False),), ((x, True),)
        cubes = [neg + c for c in c0] + [pos + c for c in c1] + cs
        # f0, f1, fs do not depend on x nor on anything above it.
        f = self.mk(x, self.or_(f0, fs), self.or_(f1, fs))
        if len(self._isop) > self.max_cache:
            self._isop.clear()
        self._isop[(lo_f, up_f)] = (cubes, f)
        return cubes, f

    def _cofactors(self, u: int, v: int) -> tuple[int, int]:
        if self._var[u] == v:
            return self._lo[u], self._hi[u]
        return u, u


def exclusive_letters(m: BDD, groups: Iterable[Iterable[str]], var: Mapping[str, int]) -> int:
    """The letters in which at most one proposition of each group holds.

    ``var`` maps each proposition to its BDD variable.  This is the alphabet
    of a spec with ``exclusive`` groups (DESIGN 2.3).  Built bottom-up, one
    group at a time, in a number of nodes linear in the group's size.
    """
    allowed = TRUE
    for group in groups:
        vs: Sequence[int] = sorted({var[p] for p in group}, reverse=True)
        none, one = TRUE, TRUE  # below: "none of these holds", "at most one holds"
        for v in vs:
            none, one = m.mk(v, none, FALSE), m.mk(v, one, none)
        allowed = m.and_(allowed, one)
    return allowed
