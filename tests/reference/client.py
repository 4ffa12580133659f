"""Client of the reference compiler (ltlf2dfa 2.0.0 + MONA), for the main venv.

Never imports ltlf2dfa: it runs ``ltlf2dfa_worker.py`` with the reference
venv's Python as one long-lived subprocess and talks JSON lines to it, so a
batch of formulas pays the start-up (sympy, lark) once. Each answer becomes a
``ReferenceDFA`` read with OUR conventions (DESIGN 3): traces are non-empty,
and ``min_states`` is the size of the minimal complete DFA of the formula's
non-empty models, re-minimised here because ltlf2dfa also accepts the empty
trace for some formulas (``G a``, ``WX a``, ``true``, ``!a``), which can cost
one state.

The Python used is ``$RLAF_REFERENCE_PYTHON``, else ``<repo>/.venv-ref/bin/python``
(``make reference`` creates it).

Example (needs the reference venv, so it is not a doctest; test_reference.py
runs the same calls)::

    with Reference() as ref:
        dfa = ref.compile("G(a -> F b)")
        dfa.min_states, dfa.accepts([{"a"}, {"b"}])   # (3, True)
"""

from __future__ import annotations

import itertools
import json
import os
import queue
import shutil
import subprocess
import tempfile
import threading
from collections import deque
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
WORKER = HERE / "ltlf2dfa_worker.py"


class ReferenceUnavailable(RuntimeError):
    """The reference cannot run here (no reference venv, no ltlf2dfa, no mona)."""


class ReferenceFailure(RuntimeError):
    """ltlf2dfa/MONA failed on one formula.

    ``kind``: ``timeout``, ``mona-crash`` (MONA died, a limit of the
    reference rather than a verdict) or ``error``.
    """

    def __init__(self, formula: str, kind: str, message: str) -> None:
        super().__init__(f"{kind}: {message} [formula: {formula}]")
        self.formula, self.kind, self.message = formula, kind, message


def reference_python() -> Path:
    """The interpreter of the reference venv."""
    env = os.environ.get("RLAF_REFERENCE_PYTHON")
    return Path(env) if env else REPO / ".venv-ref" / "bin" / "python"


def unavailable_reason() -> str | None:
    """Why the reference cannot run here, or None if it looks runnable.

    A cheap check (files and PATH); the worker's own start-up check is the
    final word (``Reference.start`` raises ``ReferenceUnavailable``).
    """
    python = reference_python()
    if not python.exists():
        return (f"reference venv missing: {python} does not exist (run `make reference`, "
                "or set RLAF_REFERENCE_PYTHON)")
    if shutil.which("mona") is None:
        return "the `mona` program is not on PATH (run `make reference`, or apt-get install mona)"
    return None


# --- the reference DFA ------------------------------------------------------------------------

Cube = tuple[int, int, int]  # (care mask, value mask, destination) over the props' bits


@dataclass(frozen=True, eq=False)
class ReferenceDFA:
    """ltlf2dfa's DFA of one formula, read on non-empty traces.

    ``edges[q]`` lists cubes ``(care, value, dst)``: a letter (bit i = props[i]
    true) takes the edge when ``letter & care == value``. ``mona_states``
    counts MONA's states, its extra start state included.
    """

    formula: str
    ltlf2dfa_formula: str
    props: tuple[str, ...]
    initial: int
    accepting: frozenset[int]
    edges: dict[int, tuple[Cube, ...]]
    mona_states: int
    empty_trace_accepted: bool
    time_mona_s: float
    time_to_dfa_s: float | None = None
    to_dfa_error: str | None = None
    _bit: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._bit.update({p: 1 << i for i, p in enumerate(self.props)})

    def letter_bits(self, letter: Iterable[str]) -> int:
        """A letter (set of true props) as a bit mask over ``props``."""
        bits = 0
        for p in letter:
            if p not in self._bit:
                raise ValueError(f"{p!r} is not a prop of {self.formula!r} ({self.props})")
            bits |= self._bit[p]
        return bits

    def step_bits(self, q: int, bits: int) -> int:
        """The successor of ``q`` on the letter ``bits``."""
        for care, value, dst in self.edges[q]:
            if bits & care == value:
                return dst
        raise AssertionError(f"MONA state {q} has no edge for letter {bits:b}")

    def step(self, q: int, letter: Iterable[str]) -> int:
        """The successor of ``q`` on ``letter`` (a set of true props)."""
        return self.step_bits(q, self.letter_bits(letter))

    def accepts(self, trace: Sequence[Iterable[str]]) -> bool:
        """Does the trace satisfy the formula? The empty trace never does."""
        if not trace:
            return False
        q = self.initial
        for letter in trace:
            q = self.step(q, letter)
        return q in self.accepting

    @cached_property
    def minimal(self) -> MinimalDFA:
        """The minimal complete DFA of the non-empty models (see ``minimise``)."""
        return minimise(self)

    @property
    def min_states(self) -> int:
        """State count of the minimal DFA of the non-empty models (DESIGN 3)."""
        return self.minimal.states


@dataclass(frozen=True)
class ReferenceTiming:
    """ltlf2dfa's times on one formula (``Reference.time``), start-up excluded.

    ``time_mona_s``: ``to_dfa(mona_dfa_out=True)`` (MONA program, MONA run,
    reading its listing); ``time_to_dfa_s``: the full ``to_dfa()`` (that plus
    sympy simplifying every guard into the DOT output), None on failure.
    """

    formula: str
    mona_states: int
    time_mona_s: float
    time_to_dfa_s: float | None
    to_dfa_error: str | None


@dataclass(frozen=True)
class MinimalDFA:
    """A minimal DFA: states ``0..states-1``, ``initial`` 0, symbolic edges as above."""

    props: tuple[str, ...]
    states: int
    accepting: frozenset[int]
    edges: dict[int, tuple[Cube, ...]]
    initial: int = 0


def _canonical(cubes: tuple[tuple[int, int, int], ...], nvars: int,
               unique: dict[Hashable, int]) -> int:
    """Id of the reduced ordered BDD of the letter -> block map the cubes give.

    ``cubes`` hold ``(care, value, block)``; they are disjoint and cover every
    letter (MONA's BDD paths). Ids are comparable across calls that share
    ``unique``, so two states map letters to blocks alike iff their ids agree.
    """
    memo: dict[tuple[Any, int], int] = {}

    def build(cs: tuple[tuple[int, int, int], ...], var: int) -> int:
        blocks = {b for _, _, b in cs}
        if len(blocks) == 1:
            return unique.setdefault(("leaf", blocks.pop()), len(unique))
        if var == nvars or not cs:
            raise AssertionError("overlapping or missing guards in MONA's output")
        key = (cs, var)
        if key in memo:
            return memo[key]
        bit = 1 << var
        if not any(care & bit for care, _, _ in cs):
            node = build(cs, var + 1)
        else:
            lo = build(tuple(c for c in cs if not (c[0] & bit) or not (c[1] & bit)), var + 1)
            hi = build(tuple(c for c in cs if not (c[0] & bit) or (c[1] & bit)), var + 1)
            node = lo if lo == hi else unique.setdefault(("node", var, lo, hi), len(unique))
        memo[key] = node
        return node

    return build(cubes, 0)


def minimise(dfa: ReferenceDFA) -> MinimalDFA:
    """Minimal complete DFA of ``dfa``'s language minus the empty trace.

    A fresh non-accepting start state copies the edges of ltlf2dfa's start
    (which may be accepting, i.e. accept the empty trace); then the states
    reachable from it are refined Moore-style. Edges stay symbolic (MONA's
    cubes): a state's signature is its block and the canonical BDD of
    "letter -> block of the successor", so large alphabets (resp_10: 20 props)
    cost the size of MONA's BDDs, not 2^|props|.
    """
    start = max(dfa.edges) + 1
    edges = dict(dfa.edges)
    edges[start] = edges[dfa.initial]
    order, seen = [start], {start}
    todo = deque([start])
    while todo:
        q = todo.popleft()
        for _, _, dst in edges[q]:
            if dst not in seen:
                seen.add(dst)
                order.append(dst)
                todo.append(dst)
    block = {q: int(q in dfa.accepting and q != start) for q in order}
    count = len(set(block.values()))
    while True:
        unique: dict[Hashable, int] = {}
        sig = {
            q: (block[q], _canonical(tuple((c, v, block[d]) for c, v, d in edges[q]),
                                     len(dfa.props), unique))
            for q in order
        }
        numbering: dict[tuple[int, int], int] = {}
        for q in order:  # start first, so it gets block 0
            numbering.setdefault(sig[q], len(numbering))
        block = {q: numbering[sig[q]] for q in order}
        if len(numbering) == count:
            break
        count = len(numbering)
    rep = {}
    for q in order:
        rep.setdefault(block[q], q)
    min_edges = {b: tuple((c, v, block[d]) for c, v, d in edges[q]) for b, q in rep.items()}
    accepting = frozenset(block[q] for q in order if q in dfa.accepting and q != start)
    return MinimalDFA(dfa.props, count, accepting, min_edges)


# --- comparing with another DFA ---------------------------------------------------------------


class DFALike(Protocol):
    """What ``counterexample`` needs of our DFA (rlaf_spec.DFA has it)."""

    @property
    def initial(self) -> Any: ...
    @property
    def accepting(self) -> Any: ...
    def step(self, q: Any, letter: set[str]) -> Any: ...


def letters(props: Sequence[str]) -> list[frozenset[str]]:
    """All 2^|props| letters, as frozensets."""
    return [frozenset(c) for r in range(len(props) + 1) for c in itertools.combinations(props, r)]


def counterexample(ref: ReferenceDFA, other: DFALike,
                   alphabet: Sequence[frozenset[str]] | None = None,
                   max_letters: int = 4096) -> list[set[str]] | None:
    """A shortest non-empty trace on which ``ref`` and ``other`` disagree, or None.

    Exact: breadth-first search of the product over ``alphabet``, by default
    all letters of ``ref.props`` (then at most ``max_letters`` of them).
    """
    alphabet = list(alphabet) if alphabet is not None else letters(ref.props)
    if len(alphabet) > max_letters:
        raise ValueError(f"{len(alphabet)} letters is more than max_letters={max_letters}")
    bits = [ref.letter_bits(a) for a in alphabet]
    start = (ref.initial, other.initial)
    parent: dict[tuple[Any, Any], tuple[tuple[Any, Any], frozenset[str]] | None] = {start: None}
    todo = deque([start])
    while todo:
        pair = todo.popleft()
        qr, qo = pair
        for a, b in zip(alphabet, bits, strict=True):
            nxt = (ref.step_bits(qr, b), other.step(qo, set(a)))
            if nxt in parent:
                continue
            parent[nxt] = (pair, a)
            if (nxt[0] in ref.accepting) != (nxt[1] in other.accepting):
                trace: list[set[str]] = []
                node: tuple[Any, Any] | None = nxt
                while parent[node] is not None:  # type: ignore[index]
                    node, letter = parent[node]  # type: ignore[index, misc]
                    trace.append(set(letter))
                return trace[::-1]
            todo.append(nxt)
    return None


# --- the worker process -----------------------------------------------------------------------


class Reference:
    """A running reference worker; use as a context manager.

    ``timeout`` (seconds) bounds each of ltlf2dfa's two runs on a formula
    (MONA, and with ``full=True`` also the complete ``to_dfa()``); 0 means
    none. ``compact`` rewrites ``G``/``R``/``->``/``<->`` before ltlf2dfa sees
    them (see ``ltlf.to_ltlf2dfa``): the same language, a MONA input that
    does not blow up; use it for cross-checks, not for timing ltlf2dfa.
    Answers are cached per (formula, props, full).
    """

    def __init__(self, timeout: float = 60.0, mona_memory_mb: int = 4096,
                 python: Path | None = None, compact: bool = False) -> None:
        self.timeout = timeout
        self.compact = compact
        self.mona_memory_mb = mona_memory_mb
        self.python = python or reference_python()
        self.proc: subprocess.Popen[str] | None = None
        self.info: dict[str, Any] = {}
        self._lines: queue.Queue[str | None] = queue.Queue()
        # The worker's stderr, kept to explain a crash; closed with the client.
        self._stderr = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115
        self._cache: dict[tuple[str, tuple[str, ...] | None, bool], ReferenceDFA] = {}
        self._count = 0

    def __enter__(self) -> Reference:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Start the worker; raises ``ReferenceUnavailable`` with the reason."""
        if self.proc is not None:
            return
        reason = unavailable_reason() if self.python == reference_python() else None
        if reason is None and not self.python.exists():
            reason = f"{self.python} does not exist"
        if reason:
            raise ReferenceUnavailable(reason)
        self.proc = subprocess.Popen(
            [str(self.python), str(WORKER), "--mona-memory-mb", str(self.mona_memory_mb)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr,
            text=True, bufsize=1, start_new_session=True,
        )
        self._lines = queue.Queue()
        stdout = self.proc.stdout
        assert stdout is not None

        def pump() -> None:
            for line in stdout:
                self._lines.put(line)
            self._lines.put(None)

        threading.Thread(target=pump, daemon=True).start()
        try:
            hello = self._read(120.0)
        except ReferenceFailure as exc:
            self.close()
            raise ReferenceUnavailable(f"reference worker did not start: {exc.message}") from None
        if not hello.get("ready"):
            self.close()
            raise ReferenceUnavailable(f"reference worker: {hello.get('error')}")
        self.info = hello

    def close(self) -> None:
        """Stop the worker (and any MONA it runs)."""
        proc, self.proc = self.proc, None
        if proc is None:
            return
        if proc.stdin:
            proc.stdin.close()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def _stderr_tail(self) -> str:
        self._stderr.seek(0)
        return "".join(self._stderr.readlines()[-5:]).strip()

    def _read(self, wait: float | None) -> dict[str, Any]:
        try:
            line = self._lines.get(timeout=wait)
        except queue.Empty:
            self.close()
            raise ReferenceFailure("", "timeout", "the reference worker stopped answering") \
                from None
        if line is None:
            self.close()
            raise ReferenceFailure("", "error",
                                   f"the reference worker died: {self._stderr_tail()}")
        return json.loads(line)

    def compile(self, formula: str, props: Sequence[str] | None = None,
                full: bool = False) -> ReferenceDFA:
        """ltlf2dfa's DFA of ``formula`` (our syntax) over ``props``.

        ``props`` defaults to the formula's atoms, sorted. ``full`` also times
        ltlf2dfa's whole ``to_dfa()`` (``time_to_dfa_s``). Raises
        ``ReferenceFailure`` when ltlf2dfa/MONA fails or times out.
        """
        key = (formula, tuple(props) if props is not None else None, full)
        if key in self._cache:
            return self._cache[key]
        dfa = _from_answer(formula, self._ask(formula, props, full=full, dfa=True))
        self._cache[key] = dfa
        return dfa

    def mona_program(self, formula: str, props: Sequence[str] | None = None) -> str:
        """ltlf2dfa's MONA program (its MSO encoding) of ``formula``, without running MONA."""
        return str(self._ask(formula, props, full=False, dfa=False, program=True)["program"])

    def _ask(self, formula: str, props: Sequence[str] | None, full: bool,
             dfa: bool, program: bool = False) -> dict[str, Any]:
        self.start()
        assert self.proc is not None and self.proc.stdin is not None
        self._count += 1
        ident = f"q{self._count}"
        request = {"id": ident, "formula": formula, "props": list(props) if props else None,
                   "timeout": self.timeout, "full": full, "dfa": dfa, "compact": self.compact,
                   "program": program}
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        wait = None if not self.timeout else 2 * self.timeout + 60
        answer = self._read(wait)
        if answer.get("id") != ident:
            self.close()
            raise ReferenceFailure(formula, "error", f"out-of-order answer {answer.get('id')}")
        if not answer["ok"]:
            raise ReferenceFailure(formula, answer["kind"], answer["error"])
        return answer

    def time(self, formula: str, props: Sequence[str] | None = None) -> ReferenceTiming:
        """Time ltlf2dfa on ``formula`` without shipping its DFA back.

        Runs ``to_dfa(mona_dfa_out=True)`` and the full ``to_dfa()``; raises
        ``ReferenceFailure`` if the first fails or times out (a failure of the
        second is ``to_dfa_error``).
        """
        answer = self._ask(formula, props, full=True, dfa=False)
        return ReferenceTiming(formula, answer["mona_states"], answer["time_mona_s"],
                               answer.get("time_to_dfa_s"), answer.get("to_dfa_error"))

    def compile_many(self, formulas: Iterable[str], full: bool = False,
                     on_result: Callable[[str, ReferenceDFA | ReferenceFailure], None]
                     | None = None) -> dict[str, ReferenceDFA | ReferenceFailure]:
        """Compile each formula through the one worker; failures are values here."""
        out: dict[str, ReferenceDFA | ReferenceFailure] = {}
        for f in formulas:
            try:
                out[f] = self.compile(f, full=full)
            except ReferenceFailure as exc:
                out[f] = exc
            if on_result:
                on_result(f, out[f])
        return out


def _from_answer(formula: str, answer: dict[str, Any]) -> ReferenceDFA:
    props = tuple(answer["props"])
    edges: dict[int, list[Cube]] = {}
    for src, pattern, dst in answer["transitions"]:
        care = value = 0
        for i, ch in enumerate(pattern):
            if ch != "X":
                care |= 1 << i
                if ch == "1":
                    value |= 1 << i
        edges.setdefault(src, []).append((care, value, dst))
    return ReferenceDFA(
        formula=formula, ltlf2dfa_formula=answer["ltlf2dfa_formula"], props=props,
        initial=answer["initial"], accepting=frozenset(answer["accepting"]),
        edges={q: tuple(cs) for q, cs in edges.items()}, mona_states=answer["mona_states"],
        empty_trace_accepted=answer["empty_trace_accepted"], time_mona_s=answer["time_mona_s"],
        time_to_dfa_s=answer.get("time_to_dfa_s"), to_dfa_error=answer.get("to_dfa_error"),
    )
