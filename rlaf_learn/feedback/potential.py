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

__all__ = ["Potential", "done_states", "levels_beyond", "potential_reward", "sink_states",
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


def potential_reward(dfa: DFA, phi: Potential, step_cost: float, gamma: float
                     ) -> Callable[[Transitions], np.ndarray]:
    """The reward of replayed transitions under the potential ``phi`` (module doc); ``phi``
    is called on the live rows only (0 is put in done DFA states here)."""
    c, g = step_cost, gamma
    done, sink = done_states(dfa), sink_states(dfa)

    def masked(obs: dict[str, np.ndarray], q: np.ndarray, stored: np.ndarray | None
               ) -> np.ndarray:
        out = np.zeros(q.size)
        live = ~done[q]
        if live.any():
            out[live] = phi({k: v[live] for k, v in obs.items()}, q[live],
                            None if stored is None else stored[live])
        return out

    def reward(t: Transitions) -> np.ndarray:
        # both sides in one call of phi (one network call for a learned potential)
        n = len(t)
        stored = None if t.dist is None or t.next_dist is None else np.concatenate(
            [t.dist, t.next_dist])
        both = masked({k: np.concatenate([v, t.next_obs[k]]) for k, v in t.obs.items()},
                      np.concatenate([t.q, t.next_q]), stored)
        base = -c - np.where(sink[t.next_q], c * g / (1.0 - g), 0.0)
        return base + g * both[n:] - both[:n]

    return reward
