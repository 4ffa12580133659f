"""Scores of trajectories read off the DFA: the automaton's feedback (DESIGN 5).

Second stage of the RLAF reward pipeline: segments
(:mod:`rlaf_learn.feedback.trajectories`) get a score here; the scores become
preferences (:mod:`rlaf_learn.feedback.preferences`) that train the reward model.

Subtask-based score, ``w_s * N_s - w_d * d``:

- ``N_s`` is the progress achieved **within** the segment: the progress level
  (:func:`rlaf_spec.analysis.progress_level`) of the DFA state at its end
  minus that of the DFA state it started in. Segments drawn from the coverage
  distribution start mid-task; scoring the absolute level would rank a
  segment that starts near the goal and idles above one that achieves two
  subgoals, and that difference comes from the start distribution, not from
  the actions the reward model should learn to judge. (``relative=False`` in
  :class:`ScoreWeights` gives the absolute level; for start-state rollouts
  both are the same.) Ending in a rejecting sink counts as progress below any
  progress a live segment can make.
- ``d`` is the env's distance (``ScoreWeights.distance``: shortest paths on
  the state graph by default, or straight-line or city-block distances
  between positions, or none; ``TabularModel.distances_of``) from
  the final env state to the nearest next subgoal of the final DFA state
  (:func:`rlaf_spec.analysis.next_subgoals`): 0 in an accepting state or when
  the next progress needs no particular proposition, and ``cap`` (the largest
  finite distance in the env plus one) when no subgoal is reachable or the
  segment ends in a sink.

With ``w_s > w_d * cap`` (the automatic choice) one more subgoal always
outranks any distance. Transition-value score: ``sum_t Q_dfa(q_t, sigma_{t+1})``
from a teacher's table (DESIGN 5, transfer). The combined score adds the two,
the second weighted by ``w_q``.

>>> import numpy as np, rlaf_learn
>>> from rlaf_learn.tasks.product import TabularProduct
>>> from rlaf_learn.feedback.trajectories import rollout_segments
>>> p = TabularProduct.from_env("rlaf/IronSword-v0")
>>> seg = rollout_segments(p, 5, 30, np.random.default_rng(0))
>>> subtask_scores(p, seg, ScoreWeights()).shape
(5,)
>>> resolved_weights(p, ScoreWeights())
ScoreWeights(w_s=10.0, w_d=1.0, w_q=1.0, relative=True, distance='graph')
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rlaf_learn.feedback.potential import done_states
from rlaf_learn.feedback.trajectories import Segments
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec import DFA
from rlaf_spec.analysis import next_subgoals, progress_level
from rlaf_spec.errors import RlafError

__all__ = [
    "ScoreTables", "ScoreWeights", "SubgoalDistance", "combined_scores", "endpoint_scores",
    "level_table",
    "reindex_labels", "resolved_weights",
    "score_tables", "subtask_scores", "transition_value_scores",
]


@dataclass(frozen=True)
class ScoreWeights:
    """Weights of the scores; the default makes one more subgoal outrank any distance."""

    w_s: float | None = None
    """Weight of the progress ``N_s``; ``None``: ``w_d * (cap + 1)`` with ``cap`` the largest
    finite env distance plus one, strictly more than any distance term can take away."""
    w_d: float = 1.0
    """Weight of the distance ``d`` from the final state to the nearest next subgoal."""
    w_q: float = 1.0
    """Weight of the transition-value term in :func:`combined_scores`."""
    relative: bool = True
    """``N_s`` is the progress made within the segment (end level minus start level);
    ``False``: the absolute progress level of the final DFA state."""
    distance: str = "graph"
    """Which distance ``d`` is: one of rlaf_learn.envs.base.DISTANCES."""


@dataclass(frozen=True, eq=False)
class ScoreTables:
    """What scoring needs, precomputed once per product.

    ``level[q]``: progress level (a rejecting sink gets ``lo - (hi - lo) - 1``
    with ``lo``, ``hi`` the lowest and highest live levels, so entering one is
    worse than any live outcome); ``subgoal_distance[q, s]``: distance from
    env state ``s`` to the nearest next subgoal of ``q``, capped at ``cap``.
    """

    level: np.ndarray
    subgoal_distance: np.ndarray
    cap: float


_TABLES: weakref.WeakKeyDictionary[TabularProduct, dict[str, ScoreTables]] = \
    weakref.WeakKeyDictionary()


def score_tables(product: TabularProduct, distance: str = "graph") -> ScoreTables:
    """The :class:`ScoreTables` of ``product`` with the ``distance`` of
    :data:`~rlaf_learn.envs.base.DISTANCES` (computed on first use, then cached)."""
    by_kind = _TABLES.setdefault(product, {})
    tables = by_kind.get(distance)
    if tables is None:
        tables = by_kind[distance] = _build_tables(product, distance)
    return tables


def level_table(dfa: DFA) -> np.ndarray:
    """``(Q,)``: the progress level of each DFA state, a rejecting sink's
    ``lo - (hi - lo) - 1`` with ``lo``, ``hi`` the lowest and highest live levels (entering
    one is worse than any live outcome)."""
    levels = np.array([progress_level(dfa, q) for q in range(dfa.states)], dtype=np.float64)
    live = np.isfinite(levels)
    if live.any():
        lo, hi = levels[live].min(), levels[live].max()
        levels[~live] = lo - (hi - lo) - 1.0
    else:
        levels[:] = 0.0
    return levels


def _build_tables(product: TabularProduct, distance: str) -> ScoreTables:
    dfa, model = product.dfa, product.model
    distances = model.distances_of(distance)
    finite = [d[np.isfinite(d)] for d in distances.values()]
    cap = float(max((f.max() for f in finite if f.size), default=0.0)) + 1.0
    levels = level_table(dfa)
    dist = np.full((dfa.states, model.n_states), cap)
    for q in range(dfa.states):
        if product.accepting[q]:
            dist[q] = 0.0
        elif product.sink[q]:
            continue
        else:
            goals = next_subgoals(dfa, q)
            if not goals:
                # Progress that needs no proposition (e.g. a guard like `!lava`) is at hand.
                dist[q] = 0.0
                continue
            near = np.full(model.n_states, math.inf)
            for p in goals:
                if p in distances:
                    near = np.minimum(near, distances[p])
            dist[q] = np.minimum(near, cap)
    for arr in (levels, dist):
        arr.setflags(write=False)
    return ScoreTables(levels, dist, cap)


def resolved_weights(product: TabularProduct, weights: ScoreWeights) -> ScoreWeights:
    """``weights`` with an automatic ``w_s`` filled in for ``product``."""
    if weights.w_s is not None:
        return weights
    return replace(weights, w_s=weights.w_d * (score_tables(product, weights.distance).cap
                                               + 1.0))


def subtask_scores(product: TabularProduct, segments: Segments,
                   weights: ScoreWeights | None = None) -> np.ndarray:
    """``(N,)``: ``w_s * N_s - w_d * d`` of each segment (see the module doc)."""
    return endpoint_scores(product, segments.dfa_states[:, 0], segments.dfa_states[:, -1],
                           segments.states[:, -1], weights)


def endpoint_scores(product: TabularProduct, q_start: np.ndarray, q_end: np.ndarray,
                    s_end: np.ndarray, weights: ScoreWeights | None = None) -> np.ndarray:
    """The subtask score from what it reads of a segment: its first and last DFA states
    and its last env state (for segments not held as :class:`Segments`)."""
    w = resolved_weights(product, weights or ScoreWeights())
    tables = score_tables(product, w.distance)
    assert w.w_s is not None
    progress = tables.level[q_end]
    if w.relative:
        progress = progress - tables.level[q_start]
    return w.w_s * progress - w.w_d * tables.subgoal_distance[q_end, s_end]


def transition_value_scores(q_dfa: np.ndarray, segments: Segments,
                            product: TabularProduct | None = None) -> np.ndarray:
    """``(N,)``: ``sum_t q_dfa[q_t, l_{t+1}]``, the teacher's value of each transition taken.

    ``q_dfa[q, l]`` is ``Q_dfa(q, sigma)`` for DFA state ``q`` and the label set
    ``model.label_sets[l]`` of the product (a teacher trained on another env
    must be re-indexed to this env's label sets first: :func:`reindex_labels`).
    Pass ``product`` to check the shape.
    """
    q_dfa = np.asarray(q_dfa, dtype=np.float64)
    if product is not None:
        want = (product.n_dfa_states, len(product.model.label_sets))
        if q_dfa.shape != want:
            raise ValueError(f"q_dfa has shape {q_dfa.shape}; expected (DFA states, label sets) "
                            f"= {want}, columns in the order of product.model.label_sets")
    return q_dfa[segments.dfa_states[:, :-1], segments.label_ids[:, 1:]].sum(axis=1)


def combined_scores(product: TabularProduct, segments: Segments, q_dfa: np.ndarray,
                    weights: ScoreWeights | None = None) -> np.ndarray:
    """``(N,)``: subtask score plus ``w_q`` times the transition-value score.

    With ``relative`` weights (the default) the transition-value term is
    relative too, as ``N_s`` is: ``T`` times the value of staying in the start
    DFA state (its self-loop; the smallest value of the state where it has
    none) is subtracted, so that a coverage segment that starts near the goal
    and idles does not outrank one that makes progress from further back. The
    transition values are unbounded, so here one more subgoal outranks any
    distance only as far as ``w_s`` outweighs ``w_q`` times their spread.
    """
    w = weights or ScoreWeights()
    tv = transition_value_scores(q_dfa, segments, product)
    if w.relative:
        q_dfa = np.asarray(q_dfa, dtype=np.float64)
        loop = product.delta == np.arange(product.n_dfa_states)[:, None]
        stay = np.where(loop.any(axis=1), np.where(loop, q_dfa, -np.inf).max(axis=1),
                        q_dfa.min(axis=1))
        tv = tv - segments.length * stay[segments.dfa_states[:, 0]]
    return subtask_scores(product, segments, w) + w.w_q * tv


def reindex_labels(q_dfa: np.ndarray, from_labels: Sequence[frozenset[str]],
                   to_labels: Sequence[frozenset[str]], fill: float = 0.0) -> np.ndarray:
    """``q_dfa[q, l]`` with its columns moved from one env's label sets to another's.

    Label ids are per environment (``model.label_sets`` is in the order the
    labels first occur on the map), so a teacher's table must be re-indexed
    before it scores a student's segments. A label set the teacher never
    produced gets ``fill``.

    >>> a, b, w = frozenset(), frozenset({"a"}), frozenset({"w"})
    >>> reindex_labels(np.array([[1.0, 2.0]]), [a, b], [b, w, a]).tolist()
    [[2.0, 0.0, 1.0]]
    """
    q_dfa = np.asarray(q_dfa, dtype=np.float64)
    column = {frozenset(lab): i for i, lab in enumerate(from_labels)}
    out = np.full((q_dfa.shape[0], len(to_labels)), fill)
    for j, lab in enumerate(to_labels):
        i = column.get(frozenset(lab))
        if i is not None:
            out[:, j] = q_dfa[:, i]
    return out


class SubgoalDistance:
    """``d(s, q)`` on the neural route: the distance in env steps from observations to the
    nearest place where a next subgoal of ``q`` holds (0 in done states and where the next
    progress needs no particular proposition).

    Where it comes from: the env's own measure (``env.obs_distances(obs, kind)``: the
    shipped continuous envs give ``graph`` and ``euclidean``), else the distances a user's
    distance function gave with each transition (``stored``: one column per
    ``dfa.props``, :attr:`~rlaf_learn.agents.replay.Transitions.dist`), which serve
    ``kind="graph"``, the default, as the function replaces the graph distances on the
    tabular route; else (or with ``kind="none"``) 0 everywhere.
    """

    def __init__(self, dfa: DFA, env: Any, kind: str) -> None:
        self.kind = kind
        self.measure = getattr(env, "obs_distances", None) if kind != "none" else None
        done = done_states(dfa)
        self.goals = [[] if done[q] else sorted(next_subgoals(dfa, q))
                      for q in range(dfa.states)]
        column = {p: i for i, p in enumerate(dfa.props)}
        self.goal_columns = [[column[p] for p in g if p in column] for g in self.goals]

    def uses_stored(self, stored: np.ndarray | None) -> bool:
        """Whether ``stored`` distances are what this reads (no measure of the env's)."""
        if self.measure is not None or stored is None or self.kind == "none":
            return False
        if self.kind != "graph":
            raise RlafError(f"--distance {self.kind} needs an env that measures it "
                            "(obs_distances); your distance function serves --distance graph "
                            "(the default)")
        return True

    def __call__(self, obs: dict[str, np.ndarray], q: np.ndarray,
                 stored: np.ndarray | None = None) -> np.ndarray:
        near = np.zeros(q.size)
        if self.measure is not None:
            d = self.measure(obs.get("", obs), self.kind)
            for k in np.unique(q).tolist():
                if self.goals[k]:
                    at = q == k
                    near[at] = np.min([d[p][at] for p in self.goals[k] if p in d] or [0.0],
                                      axis=0)
        elif self.uses_stored(stored):
            assert stored is not None
            for k in np.unique(q).tolist():
                if self.goal_columns[k]:
                    at = q == k
                    near[at] = stored[at][:, self.goal_columns[k]].min(axis=1)
        return near
