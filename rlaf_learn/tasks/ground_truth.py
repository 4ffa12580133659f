"""Ground truth shared by every method: the ``known`` reward, success, episode length.

The ``known`` reward (DESIGN 5) is read off the DFA alone, so it works for any
spec and any environment. A step reads the letter ``sigma`` (the labels of the
state it arrives in) in DFA state ``q`` and moves to ``q' = delta(q, sigma)``;
with ``d`` the DFA distance to acceptance (:func:`rlaf_spec.analysis.distances`):

==========================  ======  =================================================
event                        reward  precise reading
==========================  ======  =================================================
goal after all subgoals       +9     ``q`` not accepting, ``q'`` accepting
correct subgoal               +3     ``q'`` not accepting and ``d(q') < d(q)``
goal otherwise                -3     no progress, and ``sigma`` holds a *goal
                                     proposition*: one that progresses only into
                                     acceptance, wherever it progresses
out of order                  -1     no progress, and ``sigma`` holds a *subgoal
                                     proposition* (one of ``next_subgoals(q)`` for
                                     some state ``q``) that is not a goal proposition
step                          -0.1   every step, added to the above
==========================  ======  =================================================

"No progress" means ``q`` is not accepting and ``d(q') >= d(q)``. Steps taken
from an accepting state (segments in which acceptance is absorbing, DESIGN
5.1) earn the step cost only. A proposition that is both an intermediate
subgoal and the final goal (``table`` in Iron Sword, ``station`` in the
warehouse) is a subgoal proposition: seen out of order it costs -1.

The trace convention is the product's: the DFA reads ``L(s0)`` at reset,
without reward; step ``t`` reads ``L(s_t)``. :func:`known_reward_table` gives
the reward as an array ``r[q, label_id]`` (step cost included) for the batched
product.

>>> import rlaf_spec
>>> dfa = rlaf_spec.compile("seq(a, b)", props=["a", "b"])
>>> w = KnownReward()
>>> [round(known_reward(dfa, dfa.initial, x, w), 1) for x in ({"a"}, {"b"}, set())]
[2.9, -3.1, -0.1]
>>> outcome = episode_outcome(dfa, [set(), {"a"}, {"a"}, {"b"}])
>>> outcome.success, outcome.length, round(outcome.true_return, 1)
(True, 3, 10.7)
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from rlaf_spec import DFA
from rlaf_spec.analysis import distances, next_subgoals

__all__ = [
    "EpisodeOutcome", "KnownReward", "episode_outcome", "event_props", "known_reward",
    "known_reward_function", "known_reward_table", "success", "true_return",
]


@dataclass(frozen=True)
class KnownReward:
    """Weights of the hand-crafted ``known`` reward (DESIGN 5)."""

    subgoal: float = 3.0
    """A transition to a non-accepting DFA state strictly closer to acceptance."""
    goal: float = 9.0
    """A transition into an accepting state."""
    out_of_order: float = -1.0
    """A subgoal proposition seen without progress."""
    goal_otherwise: float = -3.0
    """A goal proposition seen without acceptance."""
    step: float = -0.1
    """Added on every step."""


@dataclass(frozen=True)
class EpisodeOutcome:
    """Ground truth of one episode: did the DFA accept, in how many steps, true return."""

    success: bool
    length: int
    true_return: float


def event_props(dfa: DFA) -> tuple[frozenset[str], frozenset[str]]:
    """``(subgoal_props, goal_props)`` of a DFA, as the table above defines them.

    Subgoal propositions are those of ``next_subgoals(q)`` for any state ``q``;
    goal propositions are the subgoal propositions whose progress (reading the
    single letter ``{p}``) leads into acceptance from every state where it
    progresses.
    """
    dist = distances(dfa)
    subgoals: set[str] = set()
    for q in range(dfa.states):
        subgoals |= next_subgoals(dfa, q)
    intermediate: set[str] = set()
    for q in range(dfa.states):
        if q in dfa.accepting:
            continue
        for p in subgoals:
            q2 = dfa.step(q, {p})
            if q2 not in dfa.accepting and dist[q2] < dist[q]:
                intermediate.add(p)
    return frozenset(subgoals), frozenset(subgoals - intermediate)


def _reward(dfa: DFA, q: int, letter: frozenset[str], w: KnownReward,
            dist: dict[int, float], subgoals: frozenset[str], goals: frozenset[str]) -> float:
    if q in dfa.accepting:
        return w.step
    q2 = dfa.step(q, letter)
    if q2 in dfa.accepting:
        return w.goal + w.step
    if dist[q2] < dist[q]:
        return w.subgoal + w.step
    if letter & goals:
        return w.goal_otherwise + w.step
    if letter & subgoals:
        return w.out_of_order + w.step
    return w.step


def known_reward(dfa: DFA, q: int, letter: Collection[str],
                 weights: KnownReward | None = None) -> float:
    """The ``known`` reward of reading ``letter`` in DFA state ``q`` (step cost included)."""
    return known_reward_function(dfa, weights)(q, letter)


def known_reward_function(dfa: DFA, weights: KnownReward | None = None
                          ) -> Callable[[int, Collection[str]], float]:
    """``f(q, letter)``: :func:`known_reward` with the DFA analysis done once, memoised."""
    w = weights or KnownReward()
    subgoals, goals = event_props(dfa)
    dist = distances(dfa)
    memo: dict[tuple[int, frozenset[str]], float] = {}

    def reward(q: int, letter: Collection[str]) -> float:
        key = (q, frozenset(letter))
        if key not in memo:
            memo[key] = _reward(dfa, q, key[1], w, dist, subgoals, goals)
        return memo[key]

    return reward


def known_reward_table(dfa: DFA, label_sets: Sequence[Collection[str]],
                       weights: KnownReward | None = None) -> np.ndarray:
    """``r[q, l]``: the ``known`` reward of reading ``label_sets[l]`` in state ``q``.

    ``label_sets`` are the distinct letters the environment can produce
    (``TabularModel.label_sets``). Shape ``(dfa.states, len(label_sets))``.
    """
    reward = known_reward_function(dfa, weights)
    return np.array([[reward(q, letter) for letter in label_sets] for q in range(dfa.states)],
                    dtype=np.float64).reshape(dfa.states, len(label_sets))


def true_return(dfa: DFA, trace: Iterable[Collection[str]],
                weights: KnownReward | None = None) -> float:
    """Sum of the ``known`` reward over a trace ``L(s0), L(s1), ..., L(sn)``.

    ``L(s0)`` is read at reset without reward; each later letter is a step.
    """
    letters = [frozenset(x) for x in trace]
    if not letters:
        return 0.0
    reward = known_reward_function(dfa, weights)
    q = dfa.step(dfa.initial, letters[0])
    total = 0.0
    for letter in letters[1:]:
        total += reward(q, letter)
        q = dfa.step(q, letter)
    return total


def success(dfa: DFA, trace: Iterable[Collection[str]]) -> bool:
    """Whether the run on ``L(s0), ..., L(sn)`` reaches acceptance (where the episode ends)."""
    return any(q in dfa.accepting for q in dfa.run([frozenset(x) for x in trace])[1:])


def episode_outcome(dfa: DFA, trace: Iterable[Collection[str]],
                    weights: KnownReward | None = None) -> EpisodeOutcome:
    """Success, length (number of steps, ``len(trace) - 1``) and true return of an episode.

    The episode is cut at the first acceptance, as the product wrapper ends it.
    """
    letters = [frozenset(x) for x in trace]
    states = dfa.run(letters)
    end = next((i for i, q in enumerate(states[1:], start=1) if q in dfa.accepting), None)
    if end is not None:
        letters = letters[:end]
    return EpisodeOutcome(end is not None, max(len(letters) - 1, 0),
                          true_return(dfa, letters, weights))
