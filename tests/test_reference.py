"""Cross-check of our compiler against the reference, ltlf2dfa 2.0.0 + MONA.

For the public benchmark formulas (tests/data/ltlf_public.tsv, a copy of
shared/benchmarks/ltlf_public.tsv) with small alphabets, for hand-picked
formulas where our syntax and ltlf2dfa's differ (precedence, associativity,
``W``, ``last``, the sequence sugar), for random formulas from
``strategies.formulas`` and for the shipped specs: the same language on
non-empty traces (exactly, by a product search; plus sampled traces, also
against an independent evaluator) and, where our DFA is over the full
alphabet, the same minimal state count.

The reference runs in its own venv (``make reference``); without it these
tests skip with the reason, except under CI (``$CI`` set), where they fail.
"""

from __future__ import annotations

import csv
import itertools
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject, settings

import rlaf_spec

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference import ltlf  # noqa: E402
from reference.client import (  # noqa: E402
    Reference,
    ReferenceDFA,
    ReferenceFailure,
    ReferenceUnavailable,
    counterexample,
    letters,
)
from strategies import formulas  # noqa: E402

pytestmark = pytest.mark.reference

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = Path(__file__).resolve().parent / "data" / "ltlf_public.tsv"
MAX_PROPS = 8  # explicit letters per product step; larger members belong to the benchmark
MAX_STATES = 300
RANDOM_TRACES = 300
RANDOM_MAX_LEN = 12
EXHAUSTIVE_LEN = 4
EXHAUSTIVE_BUDGET = 5000  # traces per formula; the product search covers the rest


def public_rows() -> list[dict[str, str]]:
    with PUBLIC.open(newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def _small(row: dict[str, str]) -> bool:
    props = ltlf.atoms(ltlf.parse(row["formula"]))
    return len(props) <= MAX_PROPS and int(row["min_states"]) <= MAX_STATES


# Where ltlf2dfa's syntax differs from ours, or our constructs need rewriting
# for it: these pin down the parser as much as the compiler.
TRICKY = [
    "a & b U c",        # ours: a & (b U c); ltlf2dfa's U is looser than &
    "a -> b -> c",      # ours right-assoc; ltlf2dfa's -> is left-assoc
    "a U b R c",        # ours a U (b R c); ltlf2dfa: (a U b) R c ... and U looser than R
    "a R b U c",
    "F a & b",
    "!a U b",
    "X a | WX b",
    "a W b",
    "a W b W c",
    "G(a -> X(!a W b))",
    "last",
    "F(a & last)",
    "G(last -> a)",
    "X last",
    "a <-> X b",
    "~a && (b || c)",
    "true",
    "false",
    "!a",
    "G a",
    "WX a",
    "a R b",
    "X X X true",
    "seq(a, b)",
    "seq(a, b, a)",
    "seq(all(a, b), c)",
    "seq(a, all(b, seq(c, a)), b)",
    "all(seq(a, b), seq(b, a))",
    "repeat(3, a)",
    "seq(repeat(2, seq(a, b)), c)",
    "seq(a | b, !c) & G !(a & c)",
    "!seq(a, b) | F c",
]


@pytest.fixture(scope="module")
def reference() -> Iterator[Reference]:
    """One reference worker for the whole module (MONA is called in it)."""
    ref = Reference(timeout=60, compact=True)
    try:
        ref.start()
    except ReferenceUnavailable as exc:
        if os.environ.get("CI"):
            pytest.fail(f"reference compiler unavailable under CI: {exc}", pytrace=False)
        pytest.skip(f"reference compiler unavailable: {exc}")
    yield ref
    ref.close()


def exhaustive_traces(props: Sequence[str], max_len: int = EXHAUSTIVE_LEN,
                      budget: int = EXHAUSTIVE_BUDGET) -> Iterator[list[set[str]]]:
    """All non-empty traces up to ``max_len``, lengths cut where ``budget`` runs out."""
    alphabet = [set(a) for a in letters(props)]
    total = 0
    for n in range(1, max_len + 1):
        total += len(alphabet) ** n
        if total > budget and n > 1:
            return
        for trace in itertools.product(alphabet, repeat=n):
            yield list(trace)


def random_traces(props: Sequence[str], seed: int) -> Iterator[list[set[str]]]:
    rng = np.random.default_rng(seed)
    for _ in range(RANDOM_TRACES):
        n = int(rng.integers(1, RANDOM_MAX_LEN + 1))
        yield [{p for p in props if rng.random() < 0.4} for _ in range(n)]


def _verdicts(text: str, ours: rlaf_spec.DFA, ref: ReferenceDFA, trace: list[set[str]]) -> str:
    return (f"ours={ours.accepts(trace)} ltlf2dfa={ref.accepts(trace)} "
            f"semantics={ltlf.holds(ltlf.parse(text), trace)}")


def assert_same_language(text: str, ours: rlaf_spec.DFA, ref: ReferenceDFA, seed: int = 0,
                         alphabet: Sequence[frozenset[str]] | None = None) -> None:
    """Exact check by product search, then sampled traces against the evaluator too."""
    cex = counterexample(ref, ours, alphabet=alphabet)
    assert cex is None, (
        f"languages differ on {text!r}: trace {cex} gives {_verdicts(text, ours, ref, cex)}"
    )
    if alphabet is not None:
        return
    f = ltlf.parse(text)
    samples = itertools.chain(exhaustive_traces(ref.props), random_traces(ref.props, seed))
    for trace in samples:
        expected = ltlf.holds(f, trace)
        assert ours.accepts(trace) == expected == ref.accepts(trace), (
            f"{text!r} on {trace}: {_verdicts(text, ours, ref, trace)}"
        )


@pytest.mark.parametrize(
    "row", [r for r in public_rows() if _small(r)], ids=lambda r: r["id"]
)
def test_public_formula(reference: Reference, row: dict[str, str]) -> None:
    ours = rlaf_spec.compile(row["formula"])
    ref = reference.compile(row["formula"], props=ours.props)
    assert ref.min_states == int(row["min_states"]), "reference disagrees with the tsv"
    assert ours.states == int(row["min_states"]), (
        f"{row['id']}: {ours.states} states, minimal is {row['min_states']}"
    )
    assert_same_language(row["formula"], ours, ref, seed=len(row["formula"]))


@pytest.mark.parametrize("text", TRICKY)
def test_tricky_formula(reference: Reference, text: str) -> None:
    ours = rlaf_spec.compile(text)
    ref = reference.compile(text, props=ours.props)
    assert_same_language(text, ours, ref)
    assert ours.states == ref.min_states


@settings(max_examples=50, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(formulas(props=("a", "b", "c"), max_depth=4))
def test_random_formula(reference: Reference, formula: rlaf_spec.Formula) -> None:
    text = str(formula)
    ours = rlaf_spec.compile(formula)
    try:
        ref = reference.compile(text, props=ours.props)
    except ReferenceFailure as exc:
        if exc.kind != "mona-crash":
            raise
        reject()  # MONA's own limit, no verdict on our side
    cex = counterexample(ref, ours)
    assert cex is None, (
        f"languages differ on {text!r}: trace {cex} gives {_verdicts(text, ours, ref, cex)}"
    )
    assert ours.states == ref.min_states, (
        f"{text!r}: {ours.states} states, minimal {ref.min_states}"
    )


@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(formulas(props=("a", "b", "c"), max_depth=4))
def test_random_formula_exclusive(reference: Reference, formula: rlaf_spec.Formula) -> None:
    """Mutually exclusive letters: the reference's language restricted to them."""
    text, props = str(formula), ("a", "b", "c")
    ours = rlaf_spec.compile(formula, props=props, exclusive=[props])
    try:
        ref = reference.compile(text, props=props)
    except ReferenceFailure as exc:
        if exc.kind != "mona-crash":
            raise
        reject()
    cex = counterexample(ref, ours, alphabet=[a for a in letters(props) if len(a) <= 1])
    assert cex is None, (
        f"languages differ on {text!r} (exclusive a, b, c): trace {cex} gives "
        f"{_verdicts(text, ours, ref, cex)}"
    )


SCALE = Path(__file__).resolve().parent / "data" / "ltlf_scale.tsv"


def scale_rows() -> list[dict[str, str]]:
    with SCALE.open(newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def _mona_quick(row: dict[str, str]) -> bool:
    return bool(row["mona_s"]) and float(row["mona_s"]) < 1.0


@pytest.mark.parametrize("row", scale_rows(), ids=lambda r: r["id"])
def test_scale_formula(reference: Reference, row: dict[str, str]) -> None:
    """The scale families (issue 9): minimal counts, then the language.

    Exact product search against ltlf2dfa where the alphabet is small; else
    sampled traces against ltlf2dfa (when MONA is quick and the DFA small
    enough to ship) and always against the independent evaluator.
    """
    text = row["formula"]
    ours = rlaf_spec.compile(text)
    assert ours.states == int(row["min_states"]), (
        f"{row['id']}: {ours.states} states, minimal is {row['min_states']}")
    ref = None
    if _mona_quick(row) and ours.states <= MAX_STATES:
        ref = reference.compile(text, props=ours.props)
        assert ref.min_states == ours.states
        if len(ours.props) <= MAX_PROPS:
            cex = counterexample(ref, ours)
            assert cex is None, f"{row['id']}: languages differ on {cex}"
    f = ltlf.parse(text)
    for trace in random_traces(ours.props, seed=len(text)):
        expected = ltlf.holds(f, trace)
        assert ours.accepts(trace) == expected, (row["id"], trace)
        if ref is not None:
            assert ref.accepts(trace) == expected, (row["id"], trace)


SPECS = sorted((ROOT / "specs").glob("*.ltl"))


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_shipped_spec(reference: Reference, path: Path) -> None:
    """Specs: same language on the spec's letters (mutually exclusive groups shrink them)."""
    spec = rlaf_spec.load_spec(path)
    text = str(spec.formula)
    ref = reference.compile(text, props=spec.props)
    assert_same_language(text, spec.dfa, ref, alphabet=_spec_letters(spec))


def _spec_letters(spec: rlaf_spec.Spec) -> list[frozenset[str]]:
    """The letters a labelling function can produce under the spec's exclusive groups."""
    groups = [set(g) for g in spec.exclusive]
    return [a for a in letters(spec.props) if all(len(a & g) <= 1 for g in groups)]


def test_scale_copy_in_sync() -> None:
    """tests/data/ltlf_scale.tsv is a copy of shared/benchmarks/ltlf_scale.tsv."""
    shared = ROOT.parent / "shared" / "benchmarks" / "ltlf_scale.tsv"
    if not shared.exists():
        pytest.skip(f"no shared dir beside the repo ({shared})")
    assert SCALE.read_text() == shared.read_text(), f"re-copy {shared} to {SCALE}"


def test_public_copy_in_sync() -> None:
    """tests/data/ltlf_public.tsv is a copy of shared/benchmarks/ (a sibling of the repo)."""
    shared = ROOT.parent / "shared" / "benchmarks" / "ltlf_public.tsv"
    if not shared.exists():
        pytest.skip(f"no shared dir beside the repo ({shared})")
    assert PUBLIC.read_text() == shared.read_text(), f"re-copy {shared} to {PUBLIC}"


def test_reference_conventions(reference: Reference) -> None:
    """The reading of ltlf2dfa's output: empty trace dropped, dummy start letter skipped."""
    cases = {"true": 2, "false": 1, "G a": 3, "WX a": 4, "!a": 3, "last": 3, "a U b": 3}
    for text, states in cases.items():
        ref = reference.compile(text)
        assert ref.min_states == states, text
        assert not ref.accepts([])
    assert reference.compile("G a").empty_trace_accepted
    assert reference.compile("last").accepts([set()]) is True
    assert reference.compile("X a").accepts([set(), {"a"}]) is True
