"""Automaton transition values distilled from a teacher: ``Q_dfa(q, sigma)`` (DESIGN 5, transfer).

A teacher trained on one environment knows, through its Q-table, how much a
step is worth; the DFA is shared with the student, the env is not. So the
teacher's values are summarised on what both share, the automaton's
transitions: ``Q_dfa(q, e)`` is the **mean teacher Q-value** ``Q(s, q, a)``
over the teacher's steps that fire the DFA edge ``e`` out of ``q``, with the
number of such steps ``n(q, e)``.

Precisely:

- *the teacher's experience* is a set of rollouts of the trained teacher from
  the start state (:func:`teacher_experience`), epsilon-greedy on its Q-table,
  with epsilon spread evenly over the range it explored with in training
  (``QConfig.epsilon_start`` to ``epsilon_end``: under the linear decay every
  epsilon of that range was used equally long). A tabular teacher's Q is only
  trained where the teacher went: on states it never visited (most of the
  coverage distribution of DESIGN 5.1) its table still holds the initial 0,
  and averaging those in measured as noise. Greedy rollouts alone would fire
  only the few transitions of its optimal path; the spread of epsilon fires
  the detours and the out-of-order letters a student's segments also fire,
  from states the teacher did learn about. (Its training episodes themselves
  are not kept in a run folder.)
- *the Q-value* of a step is the teacher's ``Q(s_t, q_t, a_t)`` of the
  product state-action that fired the transition ``(q_t, L(s_{t+1}))``:
  the teacher's estimate of taking that step, its reward included. Steps
  from done DFA states are skipped (the teacher never acts there).
- *the transition* is the DFA edge read, keyed by its source state and its
  guard: in a DFA every letter ``sigma`` read in ``q`` lies in exactly one
  guard out of ``q``, so ``Q_dfa(q, sigma)`` is the value of that edge. (This
  is keyed by the letter read, not by the pair of states of a reward machine:
  a DFA has one guard per ``(q, q')`` pair, which is the disjunction of all
  the letters leading there.)

Entries that the experience never fired get a value from the rules of
:func:`letter_values`. The table is saved as JSON keyed by state and guard
(the guard as a formula of DESIGN 2.1), together with the teacher's DFA, so
it survives recompiling the same spec; :func:`for_dfa` maps it onto a
student's DFA and refuses one of another language with a one-line error.

>>> import rlaf_spec
>>> dfa = rlaf_spec.compile("seq(a, b)", props=["a", "b"])
>>> tv = distil_steps(dfa, [0, 0, 0, 1], [0, 1, 1, 2], [1.0, 2.0, 4.0, 8.0])
>>> tv.value_of(0, "a"), tv.count_of(0, "a"), tv.value_of(1, "b")
(3.0, 2, 8.0)
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlaf_learn.feedback.trajectories import Segments, concat, rollout_segments
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec import DFA
from rlaf_spec.errors import RlafError, SpecError

__all__ = ["FORMAT", "TransitionValues", "distil", "distil_steps", "edge_values", "for_dfa",
           "letter_values", "load_transition_values", "teacher_experience"]

#: The ``format`` field of a saved table.
FORMAT = "rlaf-transition-values"
VERSION = 1


@dataclass(frozen=True, eq=False)
class TransitionValues:
    """``Q_dfa`` of each DFA edge: ``value[q, q2]`` (mean teacher Q), ``count[q, q2]`` (n).

    ``value`` is NaN where the edge ``q -> q2`` was never fired (or does not
    exist). ``source`` says where the values come from (teacher env, method,
    run folder, how the experience was drawn), for the record.
    """

    dfa: DFA
    value: np.ndarray
    count: np.ndarray
    source: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        want = (self.dfa.states, self.dfa.states)
        if np.shape(self.value) != want or np.shape(self.count) != want:
            raise ValueError(f"value and count must have shape {want} (DFA states squared); "
                             f"got {np.shape(self.value)} and {np.shape(self.count)}")

    def _edge(self, q: int, guard: str) -> int:
        for dst, text in self.dfa.successors(q).items():
            if text == guard:
                return dst
        raise KeyError(f"no edge with guard {guard!r} out of state {q}")

    def value_of(self, q: int, guard: str) -> float:
        """``Q_dfa`` of the edge out of ``q`` with guard text ``guard`` (NaN: never fired)."""
        return float(self.value[q, self._edge(q, guard)])

    def count_of(self, q: int, guard: str) -> int:
        """``n(q, guard)``: how many teacher steps fired that edge."""
        return int(self.count[q, self._edge(q, guard)])

    def to_json(self) -> dict[str, Any]:
        """The JSON form: the teacher's DFA and one entry per edge ``(state, guard)``."""
        entries = []
        for t in self.dfa.iter_transitions():
            n = int(self.count[t.src, t.dst])
            v = float(self.value[t.src, t.dst])
            entries.append({"state": t.src, "guard": t.guard, "dst": t.dst,
                            "value": v if n and math.isfinite(v) else None, "count": n})
        return {"format": FORMAT, "version": VERSION, "source": dict(self.source),
                "dfa": self.dfa.to_json(), "transitions": entries}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_json` to ``path`` (atomically: a temporary file renamed over it)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1), encoding="utf-8")
        tmp.replace(path)
        return path

    @classmethod
    def from_json(cls, data: Any, where: str = "transition values") -> TransitionValues:
        """The table :meth:`to_json` gave, every field checked (errors name ``where``)."""
        def bad(what: str) -> RlafError:
            return RlafError(f"{where}: {what}; write it with `rlaf transfer` or "
                             "TransitionValues.save")

        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise bad(f"not a transition-value table (expected \"format\": \"{FORMAT}\")")
        if data.get("version") != VERSION:
            raise bad(f"version {data.get('version')!r}; this rlaf reads version {VERSION}")
        try:
            dfa = DFA.from_json(data.get("dfa"))
        except SpecError as exc:
            raise bad(f"its \"dfa\" is not a DFA ({exc.message})") from None
        n_q = dfa.states
        value = np.full((n_q, n_q), np.nan)
        count = np.zeros((n_q, n_q), dtype=np.int64)
        entries = data.get("transitions")
        if not isinstance(entries, list):
            raise bad("\"transitions\" must be a list")
        guards = {q: {g: d for d, g in dfa.successors(q).items()} for q in range(n_q)}
        for i, e in enumerate(entries):
            if not isinstance(e, dict):
                raise bad(f"transitions[{i}] is not an object")
            q, guard, n, v = e.get("state"), e.get("guard"), e.get("count"), e.get("value")
            if not (isinstance(q, int) and 0 <= q < n_q):
                raise bad(f"transitions[{i}].state {q!r} is not a state 0..{n_q - 1}")
            if not isinstance(guard, str) or guard not in guards[q]:
                raise bad(f"transitions[{i}].guard {guard!r} is not the guard of an edge out "
                          f"of state {q} (its guards: {', '.join(sorted(guards[q]))})")
            if not (isinstance(n, int) and n >= 0):
                raise bad(f"transitions[{i}].count {n!r} must be an integer >= 0")
            if n and not (isinstance(v, int | float) and math.isfinite(v)):
                raise bad(f"transitions[{i}].value {v!r} must be a finite number "
                          "(count > 0)")
            dst = guards[q][guard]
            count[q, dst] = n
            value[q, dst] = float(v) if n and v is not None else np.nan
        source = data.get("source", {})
        return cls(dfa, value, count, source if isinstance(source, dict) else {})


def load_transition_values(path: str | os.PathLike[str], dfa: DFA | None = None
                           ) -> TransitionValues:
    """Read a saved table; with ``dfa``, map it onto that DFA's states (:func:`for_dfa`)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RlafError(f"{path}: cannot read the transition-value table "
                        f"({exc.strerror or exc})") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise RlafError(f"{path}: not a JSON transition-value table ({exc})") from None
    tv = TransitionValues.from_json(data, str(path))
    return tv if dfa is None else for_dfa(tv, dfa, str(path))


def distil_steps(dfa: DFA, src: Sequence[int] | np.ndarray, dst: Sequence[int] | np.ndarray,
                 values: Sequence[float] | np.ndarray,
                 source: Mapping[str, Any] | None = None) -> TransitionValues:
    """The table of a list of teacher steps: step ``i`` fired ``src[i] -> dst[i]`` with
    teacher Q-value ``values[i]``; ``Q_dfa`` is the mean per edge, ``n`` the count."""
    src = np.asarray(src, dtype=np.int64)
    dst = np.asarray(dst, dtype=np.int64)
    vals = np.asarray(values, dtype=np.float64)
    if not src.shape == dst.shape == vals.shape or src.ndim != 1:
        raise ValueError("src, dst and values must be 1-D arrays of one length")
    n_q = dfa.states
    if src.size and (min(src.min(), dst.min()) < 0 or max(src.max(), dst.max()) >= n_q):
        raise ValueError(f"DFA states must be in 0..{n_q - 1}")
    if not np.isfinite(vals).all():
        raise RlafError("the teacher's Q-values are not all finite; the teacher diverged")
    edge = src * n_q + dst
    count = np.bincount(edge, minlength=n_q * n_q).reshape(n_q, n_q)
    total = np.bincount(edge, vals, minlength=n_q * n_q).reshape(n_q, n_q)
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return TransitionValues(dfa, value, count.astype(np.int64), dict(source or {}))


def teacher_experience(product: TabularProduct, q_table: np.ndarray, rng: np.random.Generator,
                       n_rollouts: int = 1000, length: int | None = None,
                       epsilon: tuple[float, float] = (0.05, 1.0), levels: int = 20,
                       coverage: bool = False) -> Segments:
    """The teacher's experience of the module doc: ``n_rollouts`` rollouts of ``length``
    steps (default: the episode limit) of the Q-table ``q_table`` (``(S*Q, A)``), in
    ``levels`` equal groups with epsilon evenly spaced over ``epsilon`` (low, high);
    from the start state, or from the coverage distribution with ``coverage``."""
    lo, hi = epsilon
    if not 0.0 <= lo <= hi <= 1.0:
        raise ValueError(f"epsilon range {epsilon} must satisfy 0 <= low <= high <= 1")
    if n_rollouts < 1 or levels < 1:
        raise ValueError("need n_rollouts >= 1 and levels >= 1")
    length = length or product.max_episode_steps
    if length is None:
        raise ValueError("give length: the product has no episode step limit")
    policy = np.asarray(q_table).reshape(product.n_env_states, product.n_dfa_states,
                                         product.n_actions)
    levels = min(levels, n_rollouts)
    sizes = np.full(levels, n_rollouts // levels)
    sizes[:n_rollouts % levels] += 1
    eps = np.linspace(lo, hi, levels) if levels > 1 else np.array([lo])
    parts = [rollout_segments(product, int(k), length, rng, policy=policy, coverage=coverage,
                              epsilon=float(e)) for k, e in zip(sizes, eps, strict=True)]
    return parts[0] if len(parts) == 1 else concat(*parts)


def distil(product: TabularProduct, q_table: np.ndarray, segments: Segments,
           source: Mapping[str, Any] | None = None) -> TransitionValues:
    """``Q_dfa`` from the teacher's Q-table ``(S*Q, A)`` over the steps of ``segments``.

    Each step from a live DFA state contributes ``Q(s_t, q_t, a_t)`` to the
    edge ``q_t -> q_{t+1}`` it fired.
    """
    q_flat = np.asarray(q_table, dtype=np.float64).reshape(-1)
    n_sa = product.n_env_states * product.n_dfa_states * product.n_actions
    if q_flat.size != n_sa:
        raise ValueError(f"the Q-table has {q_flat.size} entries; this product has {n_sa} "
                         "state-actions (S*Q*A)")
    src, dst = segments.dfa_states[:, :-1], segments.dfa_states[:, 1:]
    live = ~product.done[src]
    vals = q_flat[segments.flat_sa(product)]
    return distil_steps(product.dfa, src[live], dst[live], vals[live], source)


def _witnesses(dfa: DFA, q: int) -> list[frozenset[str]]:
    """One letter per cube of every guard out of ``q`` (its true propositions)."""
    return [frozenset(p for p, v in cube.items() if v)
            for dst in dfa.successor_states(q) for cube in dfa.guard_letters(q, dst)]


def _step(dfa: DFA, q: int, letter: frozenset[str]) -> int | None:
    try:
        return dfa.step(q, letter)
    except RlafError:  # outside this DFA's alphabet (an exclusive group broken)
        return None


def state_map(teacher: DFA, student: DFA, where: str = "transition values") -> list[int]:
    """``m[q_student] = q_teacher`` for two DFAs of one language, by running both together.

    Raises a one-line :class:`RlafError` when the languages differ or the
    states cannot be paired one to one.
    """
    if not teacher.equivalent(student):
        raise RlafError(
            f"{where} were distilled for another task: the teacher's DFA "
            f"({teacher.name or 'unnamed'}, {teacher.states} states, props "
            f"{', '.join(teacher.props)}) accepts another language than the student's "
            f"({student.name or 'unnamed'}, {student.states} states, props "
            f"{', '.join(student.props)}); distil a teacher trained on the student's spec")
    to_teacher: dict[int, int] = {student.initial: teacher.initial}
    to_student: dict[int, int] = {teacher.initial: student.initial}
    todo = [(teacher.initial, student.initial)]
    while todo:
        qt, qs = todo.pop()
        for letter in {*_witnesses(teacher, qt), *_witnesses(student, qs)}:
            t2, s2 = _step(teacher, qt, letter), _step(student, qs, letter)
            if t2 is None or s2 is None:
                continue
            if to_teacher.get(s2, t2) != t2 or to_student.get(t2, s2) != s2:
                raise RlafError(f"{where}: the states of the teacher's DFA cannot be mapped "
                                f"one to one onto the student's (teacher state {t2} meets "
                                f"student state {s2} and another); both must be minimal")
            if s2 not in to_teacher:
                to_teacher[s2], to_student[t2] = t2, s2
                todo.append((t2, s2))
    missing = sorted(set(range(student.states)) - set(to_teacher))
    if missing:
        raise RlafError(f"{where}: student DFA states {missing} cannot be mapped onto the "
                        "teacher's (unreachable together); both DFAs must be minimal")
    return [to_teacher[q] for q in range(student.states)]


def for_dfa(tv: TransitionValues, dfa: DFA, where: str = "transition values"
            ) -> TransitionValues:
    """``tv`` renumbered for ``dfa`` (same language; another numbering or alphabet order)."""
    if tv.dfa == dfa:
        return tv
    m = np.array(state_map(tv.dfa, dfa, where), dtype=np.int64)
    return TransitionValues(dfa, tv.value[np.ix_(m, m)], tv.count[np.ix_(m, m)],
                            tv.source)


def edge_values(tv: TransitionValues, product: TabularProduct) -> np.ndarray:
    """``(Q, Q)``: ``Q_dfa`` of every edge of ``product.dfa``, the unfired ones filled in.

    The rules, for the entries the teacher's experience never fired:

    - out of an **accepting** state (the teacher never acts there, but segments
      go on in it, DESIGN 5.1): the largest value of a transition into
      acceptance, since being done is worth at least the step that finished;
    - out of a **rejecting sink**: the smallest value in the table;
    - any other edge: the smallest value fired out of the same state (else the
      smallest in the table): what the teacher never did is worth no more than
      the worst it did there, so it does not lure the student.

    ``tv`` is mapped onto ``product.dfa`` first (:func:`for_dfa`).
    """
    tv = for_dfa(tv, product.dfa)
    value = tv.value.astype(np.float64).copy()
    seen = (tv.count > 0) & np.isfinite(value)
    if not seen.any():
        raise RlafError("the transition-value table is empty (no teacher step fired any "
                        "transition); distil from more teacher experience")
    lowest = float(value[seen].min())
    into_accept = seen & product.accepting[None, :]
    top = float(value[into_accept].max()) if into_accept.any() else float(value[seen].max())
    for q in range(value.shape[0]):
        row = seen[q]
        if product.accepting[q]:
            fill = top
        elif product.sink[q]:
            fill = lowest
        else:
            fill = float(value[q, row].min()) if row.any() else lowest
        value[q, ~row] = fill
    return value


def letter_values(tv: TransitionValues, product: TabularProduct) -> np.ndarray:
    """``(Q, L)``: ``Q_dfa(q, sigma)`` for each label set ``sigma`` of ``product``'s env,
    the array :func:`~rlaf_learn.feedback.scoring.transition_value_scores` takes."""
    return edge_values(tv, product)[np.arange(product.n_dfa_states)[:, None], product.delta]
