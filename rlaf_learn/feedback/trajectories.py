"""Trajectories of the tabular product MDP, as fixed-length segments in arrays.

First stage of the RLAF reward pipeline (DESIGN 5): roll out segments here,
score them (:mod:`rlaf_learn.feedback.scoring`), pair and label them
(:mod:`rlaf_learn.feedback.preferences`), then fit a reward to the labels
(:mod:`rlaf_learn.feedback.reward_model`).

A :class:`Segments` holds ``N`` segments of ``T`` steps: ``states`` and
``dfa_states`` of shape ``(N, T+1)`` (the product states visited, the first
being the start), ``actions`` ``(N, T)``, and ``label_ids`` ``(N, T+1)`` (the
labels of each visited env state, as indices into ``model.label_sets``). Step
``t`` takes ``actions[:, t]`` from ``(states[:, t], dfa_states[:, t])``; the DFA
then reads ``label_ids[:, t+1]``. A whole trajectory is a :class:`Segments`
with ``N = 1`` (or one row of a larger one): a rollout from the initial state
for the episode horizon.

Segments follow the semantics of DESIGN 5.1: **acceptance is absorbing** (the
segment goes on in the accepting DFA state while the env keeps moving, so all
segments have the same length and the reward model scores the steps after
acceptance like any other), and so are rejecting sinks. By default segments
start from the coverage distribution (a random valid env cell with a random
DFA state that is neither accepting nor a sink) rather than the start state,
because random-policy rollouts from the start state rarely get past the first
subgoal.

>>> import numpy as np, rlaf_learn
>>> from rlaf_learn.tasks.product import TabularProduct
>>> p = TabularProduct.from_env("rlaf/IronSword-v0")
>>> seg = rollout_segments(p, 8, 30, np.random.default_rng(0))
>>> seg.n, seg.length, seg.flat_sa(p).shape
(8, 30, (8, 30))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rlaf_learn.agents.q_learning import greedy_actions
from rlaf_learn.tasks.product import TabularProduct

__all__ = ["Segments", "concat", "rollout_segments"]


@dataclass(frozen=True, eq=False)
class Segments:
    """``N`` product-MDP segments of ``T`` steps each, as int64 arrays (see the module doc)."""

    states: np.ndarray
    """``(N, T+1)``: env state at each time, the start first."""
    dfa_states: np.ndarray
    """``(N, T+1)``: DFA state at each time (having read the labels of that env state)."""
    actions: np.ndarray
    """``(N, T)``: action taken at each step."""
    label_ids: np.ndarray
    """``(N, T+1)``: label id (into ``model.label_sets``) of each visited env state."""

    def __post_init__(self) -> None:
        n, t1 = np.shape(self.states)
        for name, want in (("dfa_states", (n, t1)), ("actions", (n, t1 - 1)),
                           ("label_ids", (n, t1))):
            got = np.shape(getattr(self, name))
            if got != want:
                raise ValueError(f"Segments.{name} has shape {got}; expected {want} "
                                 f"to match states {(n, t1)}")
        if t1 < 1:
            raise ValueError("Segments need at least the start state (states of shape (N, T+1))")

    @property
    def n(self) -> int:
        """Number of segments ``N``."""
        return int(self.states.shape[0])

    @property
    def length(self) -> int:
        """Number of steps ``T`` in each segment."""
        return int(self.actions.shape[1])

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, index: int | slice | np.ndarray) -> Segments:
        """The segments at ``index`` (an int keeps the row as a one-segment ``Segments``)."""
        if isinstance(index, int | np.integer):
            index = slice(int(index), int(index) + 1 or None)
        return Segments(self.states[index], self.dfa_states[index], self.actions[index],
                        self.label_ids[index])

    def flat_sa(self, product: TabularProduct) -> np.ndarray:
        """``(N, T)`` int64: flat product state-action ``(s_t * Q + q_t) * A + a_t`` of each step.

        ``r(s_t, q_t, a_t)`` is the reward of the step taken from ``(s_t, q_t)``
        with ``a_t``; a reward table of shape ``(S, Q, A)`` raveled is indexed by it.
        """
        q, a = product.n_dfa_states, product.n_actions
        flat: np.ndarray = (self.states[:, :-1] * q + self.dfa_states[:, :-1]) * a + self.actions
        return flat

    @classmethod
    def from_states(cls, product: TabularProduct, states: np.ndarray, dfa_states: np.ndarray,
                    actions: np.ndarray) -> Segments:
        """Segments from recorded arrays (e.g. episodes of an agent); labels are looked up."""
        states = np.atleast_2d(np.asarray(states, dtype=np.int64))
        return cls(states, np.atleast_2d(np.asarray(dfa_states, dtype=np.int64)),
                   np.atleast_2d(np.asarray(actions, dtype=np.int64)),
                   product.label_ids[states])


def concat(a: Segments, b: Segments, *more: Segments) -> Segments:
    """The segments of ``a``, then ``b`` (then ``more``), all of the same length."""
    parts = (a, b, *more)
    lengths = {p.length for p in parts}
    if len(lengths) > 1:
        raise ValueError(f"cannot concatenate segments of lengths {sorted(lengths)}; "
                         "roll them out with the same length")
    return Segments(*(np.concatenate([getattr(p, f) for p in parts])
                      for f in ("states", "dfa_states", "actions", "label_ids")))


def _actions(policy: np.ndarray | None, s: np.ndarray, q: np.ndarray, n_actions: int,
             epsilon: float, rng: np.random.Generator) -> np.ndarray:
    n = s.shape[0]
    if policy is None:
        return np.asarray(rng.integers(n_actions, size=n))
    values = policy[s, q]  # (n, A)
    greedy = greedy_actions(values, rng.random(values.shape))
    if epsilon <= 0.0:
        return greedy
    explore = rng.random(n) < epsilon
    return np.where(explore, rng.integers(n_actions, size=n), greedy)


def rollout_segments(
    product: TabularProduct,
    n: int,
    length: int,
    rng: np.random.Generator,
    policy: np.ndarray | None = None,
    coverage: bool = True,
    epsilon: float = 0.0,
) -> Segments:
    """Roll out ``n`` segments of ``length`` steps at once, vectorised over the batch.

    ``coverage``: start from the coverage distribution
    (:meth:`TabularProduct.reset` with ``coverage=True``), else from the
    initial product state (whole trajectories). ``policy``: ``None`` for
    uniformly random actions, or an array ``Q[s, q, a]`` followed
    epsilon-greedily (greedy ties broken at random). Accepting DFA states and
    rejecting sinks are absorbing; the env keeps moving (DESIGN 5.1).
    """
    if n < 1 or length < 1:
        raise ValueError(f"need n >= 1 segments of length >= 1; got n={n}, length={length}")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon={epsilon} must be in [0, 1]")
    shape = (product.n_env_states, product.n_dfa_states, product.n_actions)
    if policy is not None:
        policy = np.asarray(policy)
        if policy.shape != shape:
            raise ValueError(f"policy has shape {policy.shape}; expected Q[s, q, a] of shape "
                            f"{shape} for this product (env states, DFA states, actions)")
    states = np.empty((n, length + 1), dtype=np.int64)
    dfa_states = np.empty((n, length + 1), dtype=np.int64)
    actions = np.empty((n, length), dtype=np.int64)
    states[:, 0], dfa_states[:, 0] = product.reset(n, rng, coverage=coverage)
    for t in range(length):
        s, q = states[:, t], dfa_states[:, t]
        a = _actions(policy, s, q, product.n_actions, epsilon, rng)
        out = product.step(s, q, a, rng)
        actions[:, t] = a
        states[:, t + 1] = out.states
        # Keep accepting states (and sinks) absorbing even when the DFA would leave them.
        dfa_states[:, t + 1] = np.where(product.done[q], q, out.dfa_states)
    return Segments(states, dfa_states, actions, product.label_ids[states])
