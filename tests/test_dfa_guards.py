"""The guard texts of ``to_json`` against their definition, written out without memos.

The serialiser (``rlaf_spec.dfa._GuardTable``) memoises pieces on shared
nodes, splits guards into factors on the diagram, joins runs of one-cube
factors and drops its scratch tables once the texts are built; all of that
must leave the text of every guard exactly what the definition below gives
(byte for byte: the JSON form is compared as text).  The definition walks
from a state's root to the target: a node where the target lies below one
branch adds its literal; one where it lies below both is the product of the
factors' covers of the whole guard (its BDD, :meth:`reach`, split by
:meth:`factors`), or, at a dominator leading to at least ``_HUB`` targets,
the letters to the dominator times the dominator's guard.
"""

from __future__ import annotations

import itertools

from hypothesis import HealthCheck, given, settings

from rlaf_spec import compile
from rlaf_spec import dfa as dfa_module
from tests.guard_hub import hub_size
from tests.strategies import formulas

SOME = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _cube_texts(table, factors):
    """The cubes of a product of factors: each factor's prime cover, cubes sorted by prop."""
    neg, pos = table._lits
    covers = [[" & ".join(pos[v] if val else neg[v] for v, val in sorted(cube))
               for cube in table.m.isop(f, f)] for f in factors]
    return [" & ".join(p) for p in itertools.product(*covers)]


def _and(a, b):
    return a + " & " + b if a and b else a or b


def _guard_cubes(table, u, t):
    """The cube texts of the guard from diagram ref ``u`` to leaf ``t``, by the definition."""
    if u < 0:
        return [""]
    var, lo, _ = table.dfa.nodes[u]
    d = table._dom[u][t]
    if t not in table._both[u]:
        lit = table._lits[d != lo][var]
        return [_and(lit, c) for c in _guard_cubes(table, d, t)]
    if d < 0 or len(table._dom[d]) < dfa_module._HUB:
        return _cube_texts(table, table.factors(table.reach(u)[t]))
    whole = _cube_texts(table, table.factors(table._path(u, d, t)))
    return [_and(a, b) for a in whole for b in _guard_cubes(table, d, t)]


def _check_texts(dfa, what):
    """Every guard of ``dfa.to_json()`` is the definition's text; returns how many."""
    dfa_module._guards.cache_clear()
    got = {(e["src"], e["dst"]): e["guard"] for e in dfa.to_json()["transitions"]}
    table = dfa_module._GuardTable(dfa)
    want = {}
    for q, root in enumerate(dfa.roots):
        for t in table.targets(root):
            cubes = _guard_cubes(table, root, t)
            want[(q, dfa_module.leaf_state(t))] = "true" if cubes == [""] else " | ".join(cubes)
    assert got == want, what
    # After to_json dropped its scratch tables, the cubes are rebuilt as a fresh table's.
    for q in range(dfa.states):
        assert dfa_module._guards(dfa).covers(q) == table.covers(q), (what, q)
    return len(want)


@SOME
@given(formulas(props=("a", "b", "c", "d"), max_depth=4))
def test_guard_texts_are_the_definitions(f):
    _check_texts(compile(f, props=("a", "b", "c", "d")), str(f))


@SOME
@given(formulas(props=("a", "b", "c", "d"), max_depth=4))
def test_guard_texts_built_on_every_dominator_are_the_definitions(f):
    with hub_size(1):
        _check_texts(compile(f, props=("a", "b", "c", "d")), str(f))


def test_guard_texts_of_the_scale_shapes_are_the_definitions():
    # Small members of the families whose guards take each route: products of
    # factors below both branches (responses with hazards, arbiters), a hub
    # dominator (nextmutex), long literal chains (seqall).
    n = 4
    texts = [
        " & ".join([f"G(r{i} -> F g{i})" for i in range(1, n + 1)] + ["G !h1", "G !h2"]),
        " & ".join([f"G(r{i} -> F g{i})" for i in range(1, n + 1)]
                   + [f"G(!(g{i} & g{j}))" for i in range(1, n + 1) for j in range(i + 1, n + 1)]),
        " & ".join([f"G(X a{i} -> b{i})" for i in range(1, n + 1)]
                   + [f"G(!(X a{i} & X a{j}))" for i in range(1, n + 1)
                      for j in range(i + 1, n + 1)]),
        "seq(all(p1, p2, p3, p4, p5), z)",
    ]
    for hub in (4, dfa_module._HUB):
        with hub_size(hub):
            assert sum(_check_texts(compile(text), text) for text in texts) > 500
