"""The compiler against the reference semantics, and the DFA's own laws."""

from __future__ import annotations

import dataclasses
import itertools

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rlaf_spec import DFA, SpecError, StateLimitError, compile, parse
from rlaf_spec import dfa as dfa_module
from rlaf_spec.dfa import equivalent
from rlaf_spec.formula import atoms
from rlaf_spec.minimise import minimise
from rlaf_spec.semantics import holds
from tests.guard_hub import hub_size
from tests.strategies import formulas, traces

PROPS = ("a", "b", "c", "d", "e")
FAST = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def all_letters(props):
    return [frozenset(c) for n in range(len(props) + 1)
            for c in itertools.combinations(props, n)]


# -- agreement with the reference evaluator --------------------------------------

@FAST
@given(formulas(props=PROPS, max_depth=4), st.lists(traces(PROPS, min_size=1, max_size=12),
                                                    min_size=1, max_size=8))
def test_dfa_accepts_exactly_the_models(f, ts):
    dfa = compile(f)
    for t in ts:
        assert dfa.accepts(t) == holds(f, t), (str(f), [sorted(x) for x in t])


@pytest.mark.parametrize("text", [
    "true", "false", "last", "!last", "X true", "WX false", "X last", "WX last",
    "X a", "WX a", "G a", "F a", "a U b", "a R b", "a W b", "F last", "G last",
    "a & !a", "a | !a", "F (a & last)", "G (a -> X b)", "G (a -> WX b)",
    "X X X a", "seq(a)", "seq(a, a)", "repeat(3, a)", "all(a)", "all(a, a)",
    "seq(all(a, b), c)", "all(seq(a, b), c)", "seq(seq(a, b), seq(b, a))",
    "all(seq(a, b), seq(b, a))", "!seq(a, b)", "seq(a, b) U c", "G seq(a, b)",
    "X seq(a, b)", "seq(a | b, a & b)", "seq(true, false)", "seq(true)",
    "F a & G !a", "(a U b) R (c W a)", "last -> a", "a <-> X b",
])
def test_edge_cases_on_all_short_traces(text):
    f = parse(text)
    dfa = compile(f)
    props = sorted(atoms(f)) or ["a"]
    letters = all_letters(props)
    for n in range(1, 5):
        for t in itertools.product(letters, repeat=n):
            assert dfa.accepts(list(t)) == holds(f, list(t)), (text, t)


# -- structure ---------------------------------------------------------------

def residual(dfa: DFA, q: int) -> DFA:
    return dataclasses.replace(dfa, initial=q)


@FAST
@given(formulas(props=PROPS, max_depth=4))
def test_minimal_complete_and_numbered(f):
    dfa = compile(f)
    assert dfa.initial == 0 and dfa.initial not in dfa.accepting
    # Every state reachable (breadth-first numbering from 0 guarantees it).
    seen, todo = {0}, [0]
    while todo:
        for d in dfa.successors(todo.pop()):
            if d not in seen:
                seen.add(d)
                todo.append(d)
    assert seen == set(range(dfa.states))
    # No two states accept the same residual language.
    for p, q in itertools.combinations(range(dfa.states), 2):
        assert not equivalent(residual(dfa, p), residual(dfa, q)), (str(f), p, q)


@FAST
@given(formulas(props=PROPS, max_depth=4))
def test_compiled_dfa_is_a_fixpoint_of_full_minimisation(f):
    # The compiler skips renumbering when no states merge (minimise(...,
    # canonical=True)): the full minimisation of its output must give the
    # output back, table for table, so == stays structural.
    dfa = compile(f)
    assert minimise(dfa.nodes, dfa.roots, dfa.accepting) == (
        dfa.nodes, dfa.roots, dfa.accepting), str(f)
    excl = compile(f, props=PROPS, exclusive=[("a", "b"), ("c", "d", "e")])
    assert minimise(excl.nodes, excl.roots, excl.accepting) == (
        excl.nodes, excl.roots, excl.accepting), str(f)


@FAST
@given(formulas(props=("a", "b", "c"), max_depth=4))
def test_guards_partition_the_alphabet(f):
    dfa = compile(f, props=("a", "b", "c"))
    for q in range(dfa.states):
        succ = dfa.successors(q)
        for letter in all_letters(("a", "b", "c")):
            hits = [d for d, g in succ.items() if holds(parse(g), [letter])]
            assert hits == [dfa.step(q, letter)], (str(f), q, sorted(letter), succ)


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(formulas(props=("a", "b", "c", "d"), max_depth=4))
def test_guards_built_on_dominators_partition_the_alphabet(f):
    # Every dominator used, however few targets it leads to: the product
    # of covers (letters to the dominator, times its own guard) is checked
    # on every letter, and its text parses back to the same letters.
    with hub_size(1):
        _check_guards(compile(f, props=("a", "b", "c", "d")), str(f))


def _check_guards(dfa, what):
    """Guards (as text, read back by the formula parser, and as cubes) pick step's state."""
    dfa_module._guards.cache_clear()
    for q in range(dfa.states):
        succ = {d: parse(g) for d, g in dfa.successors(q).items()}
        cubes = {d: dfa.guard_letters(q, d) for d in succ}
        for letter in all_letters(dfa.props):
            hits = [d for d, g in succ.items() if holds(g, [letter])]
            assert hits == [dfa.step(q, letter)], (what, q, sorted(letter))
            by_cube = [d for d, cs in cubes.items()
                       if any(all((p in letter) == v for p, v in c.items()) for c in cs)]
            assert by_cube == hits, (what, q, sorted(letter))


def _check_factor_map(dfa, what):
    """factor_map (guards split on the diagram) equals factors() of each guard's BDD (reach).

    Returns how many (node, target) guards were compared."""
    table = dfa_module._GuardTable(dfa)
    for q in range(dfa.states):
        table.factor_map(dfa.roots[q])
    for n, split in table._factor_map.items():  # every node below a root, every target
        bdds = table.reach(n)
        assert split.keys() == bdds.keys(), (what, n)
        for t, g in bdds.items():
            assert split[t] == table.factors(g), (what, n, t)
    return sum(len(split) for split in table._factor_map.values())


@FAST
@given(formulas(props=("a", "b", "c", "d"), max_depth=4))
def test_guards_split_on_the_diagram_are_the_bdds_factors(f):
    # The guard texts rely on it: the split read off the diagram, without a
    # BDD per guard, is the finest disjoint-support split of the guard's BDD.
    _check_factor_map(compile(f, props=("a", "b", "c", "d")), str(f))


def test_guards_of_wide_responses_split_as_their_bdds():
    # Responses with hazards (a smaller respavoid_8): many guards below both
    # branches of a node, products of (g_i | !r_i) and literals.
    text = " & ".join([f"G(r{i} -> F g{i})" for i in range(1, 5)] + ["G !h1", "G !h2"])
    dfa = compile(text)
    assert dfa.states == 2 ** 4 + 2
    assert _check_factor_map(dfa, text) > 1000
    _check_guards(dfa, text)


def test_guards_of_a_shared_hub_are_right():
    # nextmutex_3: every state's diagram goes through the one b-diagram
    # (8 targets), so, with the hub size lowered to 8, its guards are
    # products over that node; at the default size, the full covers.
    text = " & ".join([f"G(X a{i} -> b{i})" for i in range(1, 4)]
                      + [f"G(!(X a{i} & X a{j}))" for i in range(1, 4) for j in range(i + 1, 4)])
    for hub in (8, dfa_module._HUB):
        with hub_size(hub):
            _check_guards(compile(text), text)


def test_guards_are_short_dnf_not_letter_lists():
    dfa = compile("seq(p1, p2, p3, p4, p5, p6, p7, p8)")
    for t in dfa.transitions():
        assert len(t.guard) <= 4, t  # "!p3" / "p3" / "true": one literal, not 2^8 letters


@FAST
@given(formulas(props=PROPS, max_depth=3))
def test_json_round_trip(f):
    dfa = compile(f)
    back = DFA.from_json(dfa.to_json())
    assert back.to_json() == dfa.to_json()
    assert back == dfa


# -- documented equivalences (DESIGN 2) --------------------------------------

@pytest.mark.parametrize("left,right", [
    ("seq(a, b)", "F(a & X F b)"),
    ("seq(a, b, c)", "F(a & X F(b & X F c))"),
    ("all(a, b)", "F a & F b"),
    ("repeat(3, a)", "seq(a, a, a)"),
    ("a W b", "(a U b) | G a"),
    ("a R b", "!(!a U !b)"),
    ("G a", "!F !a"),
    ("WX a", "!X !a"),
    ("last", "!X true"),
    ("F a", "true U a"),
    ("seq(all(a, b), c)", "F(a & F(b & X F c)) | F(b & F(a & X F c))"),
    ("a & b U c", "a & (b U c)"),
    ("F a & b", "(F a) & b"),
])
def test_equivalences(left, right):
    assert compile(left) == compile(right)


def test_inequivalence_is_detected():
    assert compile("seq(a, b)") != compile("seq(b, a)")
    assert compile("X a") != compile("WX a")
    # Other alphabets: equal languages, different automata.
    assert compile("a").equivalent(compile("a", props=["a", "b"]))
    assert compile("a") != compile("a", props=["a", "b"])


def test_exclusive_groups_shrink_the_alphabet():
    free = compile("seq(a, b)")
    excl = compile("seq(a, b)", exclusive=[("a", "b")])
    assert excl.states == free.states
    assert excl.successors(0) == {0: "!a", 1: "a"}
    with pytest.raises(Exception, match="exclusive"):
        excl.step(0, {"a", "b"})
    # Under exclusivity "a & b" never happens, so this is unsatisfiable.
    dead = compile("F(a & b)", exclusive=[("a", "b")])
    assert dead.states == 1 and not dead.accepting


# -- errors and limits ---------------------------------------------------------

def test_undeclared_props_are_an_error():
    with pytest.raises(SpecError, match="`b`"):
        compile("a & b", props=["a"])


def test_state_limit_is_a_clear_error():
    with pytest.raises(StateLimitError, match="max_states=50"):
        compile("F(a & X X X X X X X X b)", max_states=50)


# -- scale (correctness at size; speed is measured in benchmarks/) -----------------

def test_scale_families_have_the_minimal_state_counts():
    seq24 = compile("seq(" + ", ".join(f"p{i}" for i in range(1, 25)) + ")")
    assert seq24.states == 25
    assert compile("F(a & " + "X(" * 10 + "b" + ")" * 10 + ")").states == 1025
    resp6 = " & ".join(f"G(a{i} -> F b{i})" for i in range(1, 7))
    assert compile(resp6).states == 65


def test_sixteen_propositions_do_not_enumerate_letters():
    # Each state reads one proposition, so its decision diagram has one node:
    # the compiler never looked at the 2^16 letters one by one.
    dfa = compile("seq(" + ", ".join(f"p{i}" for i in range(1, 17)) + ")")
    assert dfa.states == 17
    assert len(dfa.nodes) <= dfa.states


@FAST
@given(formulas(props=("a", "b", "c"), max_depth=4),
       st.lists(st.lists(st.sampled_from(["", "a", "b", "c"]), min_size=1, max_size=10),
                min_size=1, max_size=6))
def test_exclusive_alphabet_agrees_with_semantics_and_round_trips(f, words):
    dfa = compile(f, props=("a", "b", "c"), exclusive=[("a", "b", "c")])
    for w in words:
        t = [frozenset([x]) if x else frozenset() for x in w]
        assert dfa.accepts(t) == holds(f, t)
    back = DFA.from_json(dfa.to_json())
    assert back == dfa and back.to_json() == dfa.to_json()
