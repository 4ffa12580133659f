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

>>> m = BDD()
>>> a, b = m.var(0), m.var(1)
>>> m.and_(a, m.not_(b)) == m.not_(m.or_(m.not_(a), b))
True
>>> m.isop(m.or_(a, b), m.or_(a, b))
[((0, True),), ((1, True),)]
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

FALSE = 0
TRUE = 1
_TERMINAL_VAR = 1 << 60  # sorts below every real variable


Cube = tuple[tuple[int, bool], ...]


class BDD:
    """A manager owning the unique table and the operation caches."""

    def __init__(self) -> None:
        self._var: list[int] = [_TERMINAL_VAR, _TERMINAL_VAR]
        self._lo: list[int] = [0, 1]
        self._hi: list[int] = [0, 1]
        self._unique: dict[tuple[int, int, int], int] = {}
        self._and: dict[tuple[int, int], int] = {}
        self._or: dict[tuple[int, int], int] = {}
        self._not: dict[int, int] = {0: 1, 1: 0}
        self._ite: dict[tuple[int, int, int], int] = {}
        self._isop: dict[tuple[int, int], tuple[list[Cube], int]] = {}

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
            self._var.append(var)
            self._lo.append(lo)
            self._hi.append(hi)
            self._unique[key] = node
        return node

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
        if r is None:
            r = self.mk(self._var[u], self.not_(self._lo[u]), self.not_(self._hi[u]))
            self._not[u] = r
            self._not[r] = u
        return r

    def and_(self, u: int, v: int) -> int:
        if u == v or v == TRUE:
            return u
        if u == FALSE or v == FALSE:
            return FALSE
        if u == TRUE:
            return v
        if u > v:
            u, v = v, u
        key = (u, v)
        r = self._and.get(key)
        if r is None:
            vu, vv = self._var[u], self._var[v]
            if vu == vv:
                r = self.mk(vu, self.and_(self._lo[u], self._lo[v]),
                            self.and_(self._hi[u], self._hi[v]))
            elif vu < vv:
                r = self.mk(vu, self.and_(self._lo[u], v), self.and_(self._hi[u], v))
            else:
                r = self.mk(vv, self.and_(u, self._lo[v]), self.and_(u, self._hi[v]))
            self._and[key] = r
        return r

    def or_(self, u: int, v: int) -> int:
        if u == v or v == FALSE:
            return u
        if u == TRUE or v == TRUE:
            return TRUE
        if u == FALSE:
            return v
        if u > v:
            u, v = v, u
        key = (u, v)
        r = self._or.get(key)
        if r is None:
            vu, vv = self._var[u], self._var[v]
            if vu == vv:
                r = self.mk(vu, self.or_(self._lo[u], self._lo[v]),
                            self.or_(self._hi[u], self._hi[v]))
            elif vu < vv:
                r = self.mk(vu, self.or_(self._lo[u], v), self.or_(self._hi[u], v))
            else:
                r = self.mk(vv, self.or_(u, self._lo[v]), self.or_(u, self._hi[v]))
            self._or[key] = r
        return r

    def iff(self, u: int, v: int) -> int:
        return self.ite(u, v, self.not_(v))

    def ite(self, f: int, g: int, h: int) -> int:
        """``if f then g else h``."""
        if f == TRUE:
            return g
        if f == FALSE:
            return h
        if g == h:
            return g
        if g == TRUE and h == FALSE:
            return f
        if g == TRUE:
            return self.or_(f, h)
        if g == FALSE:
            return self.and_(self.not_(f), h)
        if h == FALSE:
            return self.and_(f, g)
        if h == TRUE:
            return self.or_(self.not_(f), g)
        key = (f, g, h)
        r = self._ite.get(key)
        if r is None:
            v = min(self._var[f], self._var[g], self._var[h])
            f0, f1 = self._cofactors(f, v)
            g0, g1 = self._cofactors(g, v)
            h0, h1 = self._cofactors(h, v)
            r = self.mk(v, self.ite(f0, g0, h0), self.ite(f1, g1, h1))
            self._ite[key] = r
        return r

    def _cofactors(self, u: int, v: int) -> tuple[int, int]:
        if self._var[u] == v:
            return self._lo[u], self._hi[u]
        return u, u

    # -- composition and evaluation --------------------------------------
    def compose(self, u: int, sub: Mapping[int, int], cache: dict[int, int]) -> int:
        """Replace every variable ``v`` of ``u`` by the BDD ``sub[v]``.

        ``cache`` memoises results; the caller keeps one per substitution
        (the compiler's substitution never changes, so one cache serves all).
        """
        if u <= TRUE:
            return u
        r = cache.get(u)
        if r is None:
            r = self.ite(sub[self._var[u]],
                         self.compose(self._hi[u], sub, cache),
                         self.compose(self._lo[u], sub, cache))
            cache[u] = r
        return r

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
        return self._isop_rec(lower, upper)[0]

    def _isop_rec(self, lo_f: int, up_f: int) -> tuple[list[Cube], int]:
        if lo_f == FALSE:
            return [], FALSE
        if up_f == TRUE:
            return [()], TRUE
        key = (lo_f, up_f)
        hit = self._isop.get(key)
        if hit is not None:
            return hit
        x = min(self._var[lo_f], self._var[up_f])
        l0, l1 = self._cofactors(lo_f, x)
        u0, u1 = self._cofactors(up_f, x)
        c0, f0 = self._isop_rec(self.and_(l0, self.not_(u1)), u0)
        c1, f1 = self._isop_rec(self.and_(l1, self.not_(u0)), u1)
        l_star = self.or_(self.and_(l0, self.not_(f0)), self.and_(l1, self.not_(f1)))
        cs, fs = self._isop_rec(l_star, self.and_(u0, u1))
        cubes = ([((x, False), *c) for c in c0] + [((x, True), *c) for c in c1] + cs)
        f = self.ite(self.var(x), self.or_(f1, fs), self.or_(f0, fs))
        self._isop[key] = (cubes, f)
        return cubes, f


def exclusive_letters(m: BDD, groups: Iterable[Iterable[str]], var: Mapping[str, int]) -> int:
    """The letters in which at most one proposition of each group holds.

    ``var`` maps each proposition to its BDD variable.  This is the alphabet
    of a spec with ``exclusive`` groups (DESIGN 2.3).
    """
    allowed = TRUE
    for group in groups:
        vs: Sequence[int] = [m.var(var[p]) for p in sorted(group)]
        for i, u in enumerate(vs):
            for v in vs[i + 1:]:
                allowed = m.and_(allowed, m.not_(m.and_(u, v)))
    return allowed
