"""The potential form of the neural route's shaped rewards, shared by ``online`` and the
learned potentials of ``static`` and ``dynamic`` (torch-free).

The agent is paid ``r = -c + gamma phi(s', q') - phi(s, q)`` for a replayed
transition, ``-c gamma / (1 - gamma)`` more on entering a rejecting sink (what
staying there for ever would cost) and ``phi = 0`` in done DFA states (accepting
or a sink), so that the optimal policies are those of the step-cost task (Ng et
al. 1999). ``phi`` is minus the discounted cost of the steps predicted to
acceptance, :func:`steps_value`: a distance to the nearest next subgoal (the
env's for ``online``, a learned one for the others) plus a typical gap per
further DFA level (:func:`levels_beyond`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rlaf_learn.agents.replay import Transitions
from rlaf_spec import DFA
from rlaf_spec.analysis import distances, rejecting_sinks

__all__ = ["Potential", "PotentialReward", "done_states", "levels_beyond", "sink_states",
           "steps_value"]

#: ``phi(obs, q, stored)`` of a batch of live product states: ``obs`` the observation
#: parts, ``q`` the DFA states, ``stored`` the user's distances stored with them (one
#: column per ``dfa.props``) or ``None``.
Potential = Callable[[dict[str, np.ndarray], np.ndarray, "np.ndarray | None"], np.ndarray]


def sink_states(dfa: DFA) -> np.ndarray:
    """``(Q,)`` bool: the rejecting sinks."""
    sink = np.zeros(dfa.states, bool)
    sink[list(rejecting_sinks(dfa))] = True
    return sink


def done_states(dfa: DFA) -> np.ndarray:
    """``(Q,)`` bool: accepting or a rejecting sink (an episode ends on entering one)."""
    done = sink_states(dfa)
    done[list(dfa.accepting)] = True
    return done


def levels_beyond(dfa: DFA) -> np.ndarray:
    """``(Q,)``: the DFA levels still to go after the next subgoal (``dist(q) - 1``, at
    least 0; 0 where acceptance is out of reach)."""
    dist = distances(dfa)
    return np.array([max(dist[q] - 1.0, 0.0) if math.isfinite(dist[q]) else 0.0
                     for q in range(dfa.states)])


def steps_value(steps: np.ndarray, step_cost: float, gamma: float) -> np.ndarray:
    """``-c (1 - gamma^steps) / (1 - gamma)``: the discounted cost of ``steps`` steps."""
    return -step_cost * (1.0 - gamma ** steps) / (1.0 - gamma)


class PotentialReward:
    """The reward of replayed transitions under the potential ``phi`` (module doc), a
    :class:`~rlaf_learn.agents.replay.PotentialShaped` reward: the replay buffer keeps
    its potential per stored move and DFA state. ``phi`` is called on live rows only (0
    is put in done DFA states here)."""

    def __init__(self, dfa: DFA, phi: Potential, step_cost: float, gamma: float) -> None:
        self.phi, self.step_cost, self.gamma = phi, step_cost, gamma
        self.done, self.sink = done_states(dfa), sink_states(dfa)

    def potential(self, obs: dict[str, np.ndarray], q: np.ndarray, stored: np.ndarray | None
                  ) -> np.ndarray:
        out = np.zeros(q.size)
        live = ~self.done[q]
        if live.any():
            out[live] = self.phi({k: v[live] for k, v in obs.items()}, q[live],
                                 None if stored is None else stored[live])
        return out

    def shaped(self, t: Transitions, phi: np.ndarray, next_phi: np.ndarray) -> np.ndarray:
        c, g = self.step_cost, self.gamma
        return -c - np.where(self.sink[t.next_q], c * g / (1.0 - g), 0.0) + g * next_phi - phi

    def __call__(self, t: Transitions) -> np.ndarray:
        # both sides in one call of phi (one network call for a learned potential)
        n = len(t)
        stored = None if t.dist is None or t.next_dist is None else np.concatenate(
            [t.dist, t.next_dist])
        both = self.potential({k: np.concatenate([v, t.next_obs[k]]) for k, v in t.obs.items()},
                              np.concatenate([t.q, t.next_q]), stored)
        return self.shaped(t, both[:n], both[n:])

