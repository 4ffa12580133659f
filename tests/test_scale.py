"""The compiler at scale (issue 9): many subgoals, deep nesting, bounded blow-ups.

Correctness at size, not speed (speed is measured in ``benchmarks/``): the
minimal state counts of the scale families, formulas nested 100,000 deep,
and blow-ups that stop with ``StateLimitError`` in bounded memory, measured
with ``resource`` in a fresh subprocess.  A fuzz test draws formulas of
every operator with deep nesting and large ``repeat`` counts: the compiler
answers with a DFA or a ``SpecError``, never ``RecursionError`` or
``MemoryError``.
"""

from __future__ import annotations

import csv
import json
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rlaf_spec import DFA, SpecError, StateLimitError, compile, parse
from rlaf_spec.formula import Atom, Eventually, Next, Not
from rlaf_spec.semantics import holds
from tests.reference import ltlf
from tests.strategies import deep_formulas, traces

ROOT = Path(__file__).resolve().parents[1]
SCALE = Path(__file__).resolve().parent / "data" / "ltlf_scale.tsv"


def scale_rows() -> list[dict[str, str]]:
    with SCALE.open(newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def names(n: int) -> str:
    return ", ".join(f"p{i}" for i in range(1, n + 1))


# -- the scale families ------------------------------------------------------------

@pytest.mark.parametrize("row", [r for r in scale_rows() if int(r["min_states"]) <= 4096],
                         ids=lambda r: r["id"])
def test_scale_family_state_counts(row: dict[str, str]) -> None:
    assert compile(row["formula"]).states == int(row["min_states"])


def test_all_of_14_items() -> None:
    dfa = compile(f"all({names(14)})")
    assert dfa.states == 2 ** 14
    assert dfa.accepts([{f"p{i}" for i in range(1, 15)}])
    assert not dfa.accepts([{f"p{i}"} for i in range(1, 14)])
    assert dfa.accepts([{f"p{i}"} for i in range(14, 0, -1)])


def test_all_equals_conjunction_of_eventualities() -> None:
    assert compile(f"all({names(8)})") == compile(" & ".join(f"F p{i}" for i in range(1, 9)))


@pytest.mark.parametrize("items", [names(8), "a, seq(b, c), all(d, e), repeat(2, f | g)",
                                   "seq(a, all(b, c)), all(d, seq(e, f)), g & !h"])
def test_all_as_a_formula_equals_the_matcher(items: str) -> None:
    # `all` in formula position is compiled as a conjunction of its items;
    # `seq(x) == x` keeps the matcher for the same pattern.
    assert compile(f"all({items})") == compile(f"seq(all({items}))")


def test_all_inside_seq_at_scale() -> None:
    # Every set of pending items, then `z`, then done: 2^10 + 1 states, with
    # the moves of the inner `all` remapped once per node, not per state.
    text = f"seq(all({names(10)}), z)"
    dfa = compile(text)
    assert dfa.states == 2 ** 10 + 1
    f = parse(text)
    rng = random.Random(9)
    props = [f"p{i}" for i in range(1, 11)] + ["z"]
    for _ in range(300):
        trace = [frozenset(p for p in props if rng.random() < 0.3)
                 for _ in range(rng.randint(1, 8))]
        assert dfa.accepts(trace) == holds(f, trace), trace


@pytest.mark.parametrize("text,states", [
    ("all(a, b, c, d, all(a, b, c, d, e, f))", 64),
    ("seq(all(a, b, c), all(d, e))", 8 + 3),
    ("all(seq(a, b), seq(c, d), seq(e, f))", 27),
    ("all(seq(a, all(b, c)), d)", 10),
])
def test_nested_patterns(text: str, states: int) -> None:
    f = parse(text)
    dfa = compile(f)
    assert dfa.states == states
    # And the language, on a few structured traces.
    letters = [frozenset(x) for x in ("a", "b", "c", "d", "e", "f", "ab", "cd", "")]
    import itertools
    for n in (1, 2, 3):
        for t in itertools.product(letters, repeat=n):
            assert dfa.accepts(list(t)) == holds(f, list(t)), (text, t)


def test_guards_of_a_large_dfa_round_trip() -> None:
    # 7 responses: 129 states and 16,512 edges, every edge printed once
    # (the benchmark times the larger members).
    dfa = compile(" & ".join(f"G(a{i} -> F b{i})" for i in range(1, 8)))
    data = dfa.to_json()
    assert data["states"] == 129 and len(data["transitions"]) == dfa.edge_count() == 16_512
    assert DFA.from_json(data) == dfa


_COMPILED: dict[str, DFA] = {}


@settings(max_examples=120, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.sampled_from([r for r in scale_rows() if int(r["min_states"]) <= 4096]), st.data())
def test_scale_families_agree_with_the_independent_evaluator(row, data) -> None:
    """Sampled traces: our DFA against tests/reference/ltlf.py, which shares nothing with it."""
    text = row["formula"]
    dfa = _COMPILED.get(text) or _COMPILED.setdefault(text, compile(text))
    f = ltlf.parse(text)
    for trace in data.draw(st.lists(traces(dfa.props, max_size=14), min_size=1, max_size=5)):
        assert dfa.accepts(trace) == ltlf.holds(f, trace), (row["id"], trace)


# -- deep nesting -------------------------------------------------------------------

def chain(op: type, depth: int) -> object:
    f: object = Atom("a")
    for _ in range(depth):
        f = op(f)  # type: ignore[call-arg]
    return f


@pytest.mark.parametrize("op,states", [(Not, 3), (Eventually, 2)])
def test_formula_nested_100000_deep_compiles(op: type, states: int) -> None:
    f = chain(op, 100_000)
    dfa = compile(f)  # type: ignore[arg-type]
    assert dfa.states == states
    assert len(str(f)) > 100_000
    assert hash(f) == hash(chain(op, 100_000)) and f == chain(op, 100_000)


def test_next_chain_past_the_limit_is_a_state_limit_error() -> None:
    with pytest.raises(StateLimitError):
        compile(chain(Next, 100_000), max_states=10_000)  # type: ignore[arg-type]


def test_nested_patterns_100000_deep() -> None:
    text = "seq(" * 100_000 + "a" + ")" * 100_000
    assert compile(text).states == 2


def run_python(code: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_cli_deep_formula_gives_a_dfa_or_a_positioned_error(tmp_path: Path) -> None:
    for i, text in enumerate(("!" * 100_000 + "a", "X " * 100_000 + "a",
                              "(" * 100_000 + "a" + ")" * 100_000, " & ".join(["a"] * 50_000))):
        path = tmp_path / f"deep{i}.ltl"
        path.write_text(f"task deep\nprops a\nformula {text}\n")
        proc = run_python(f"""
            import sys
            from rlaf_learn.cli import main
            sys.exit(main(["check", {str(path)!r}, "--max-states", "1000"]))
        """)
        assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
        assert proc.returncode in (0, 2), proc.stderr[-2000:]
        if proc.returncode == 2:
            assert "error:" in proc.stderr


# -- bounded blow-ups -----------------------------------------------------------------

# The peak is the process's own high-water mark (VmHWM): ``getrusage``'s ru_maxrss of a
# child can carry the size of the process it was forked from (a large pytest worker).
BOUNDED = """
    import json
    from rlaf_spec import compile, StateLimitError
    try:
        compile({text!r}, max_states={limit}, exclusive={exclusive!r})
        verdict = "compiled"
    except StateLimitError as exc:
        verdict = "limit: " + exc.message
    with open("/proc/self/status") as f:
        hwm_kb = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
    print(json.dumps({{"verdict": verdict, "maxrss_mb": hwm_kb / 1024}}))
"""


@pytest.mark.parametrize("text,limit,exclusive", [
    (f"all({names(20)})", 10_000, []),
    (f"all({names(16)})", 1_000, [[f"p{i}" for i in range(1, 17)]]),
    (" & ".join(f"G(a{i} -> F b{i})" for i in range(1, 16)), 10_000, []),
    ("F(a & " + "X " * 20 + "b)", 10_000, []),
    ("all(seq(a, b, c), seq(d, e, f), seq(g, h, i), seq(j, k, l), seq(m, n, o), "
     "seq(p, q, r), seq(s, t, u), seq(v, w, x), seq(y, z, a))", 10_000, []),
], ids=["all_20", "all_16_exclusive", "resp_15", "fxn_20", "allseq_9"])
def test_blow_up_stops_with_the_error_in_bounded_memory(text, limit, exclusive) -> None:
    proc = run_python(BOUNDED.format(text=text, limit=limit, exclusive=exclusive))
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["verdict"].startswith("limit:"), out
    assert out["maxrss_mb"] < 400, out


# -- fuzzing ------------------------------------------------------------------------

@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(deep_formulas())
def test_fuzz_deep_and_repeated_formulas(f) -> None:
    """A DFA or a SpecError: never RecursionError, MemoryError or another exception."""
    try:
        dfa = compile(f, max_states=2_000)
    except SpecError:
        return
    back = DFA.from_json(dfa.to_json()) if dfa.states <= 200 else dfa
    assert back == dfa


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(deep_formulas(max_chain=40, max_repeat=20), traces(("a", "b", "c"), max_size=8))
def test_fuzz_agrees_with_the_semantics(f, trace) -> None:
    try:
        dfa = compile(f, props=("a", "b", "c"), max_states=2_000)
    except SpecError:  # a limit, or a pattern item that is no event (e.g. `!seq(a, a)`)
        return
    assert dfa.accepts(trace) == holds(f, trace), (str(f)[:200], trace)


# -- guards: irredundant prime covers, also where factors interleave ------------------

def _cubes(guard: str) -> list[dict[str, bool]]:
    if guard == "true":
        return [{}]
    return [{lit.lstrip("!"): not lit.startswith("!") for lit in term.split(" & ")}
            for term in guard.split(" | ")]


@pytest.mark.parametrize("text", [
    # grant i or no request i, no hazard: factors {g_i, r_i} interleave with {h}
    "G(r1 -> F g1) & G(r2 -> F g2) & G(r3 -> F g3) & G !h",
    "G(X a1 -> b1) & G(X a2 -> b2) & G(X a3 -> b3) & G(!(X a1 & X a2)) & G(!(X a2 & X a3))",
    "G(a -> X (b | c)) & F(c & d) & G !(a & d)",
    "all(seq(a, b), seq(c, d)) & G(e -> !a)",
])
def test_every_guard_is_an_irredundant_prime_cover(text: str) -> None:
    import itertools

    dfa = compile(text)
    props = dfa.props
    letters = [frozenset(p for p, v in zip(props, bits, strict=True) if v)
               for bits in itertools.product((False, True), repeat=len(props))]

    def inside(cube: dict[str, bool], letter: frozenset[str]) -> bool:
        return all((p in letter) == v for p, v in cube.items())

    for t in dfa.transitions():
        on = {a for a in letters if dfa.step(t.src, a) == t.dst}
        cubes = _cubes(t.guard)
        covered = [{a for a in letters if inside(c, a)} for c in cubes]
        assert set().union(*covered) == on, t  # the guard is exactly the edge's letters
        for i, (c, letters_of_c) in enumerate(zip(cubes, covered, strict=True)):
            assert letters_of_c <= on
            for p in c:  # prime: no literal can go
                wider = {k: v for k, v in c.items() if k != p}
                assert not {a for a in letters if inside(wider, a)} <= on, (t, c, p)
            others = set().union(*(covered[:i] + covered[i + 1:]))
            assert not letters_of_c <= others, (t, c)  # irredundant: no cube can go
