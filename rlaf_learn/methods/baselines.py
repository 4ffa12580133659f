"""The automaton baselines: rewards read off the DFA by hand-written rules (DESIGN 5).

=========  =========================================================================
``known``    the hand-crafted ``known`` reward (:mod:`rlaf_learn.tasks.ground_truth`)
``shaping``  +1 a progress transition, -0.1 otherwise
``rm``       reward machine: +5 progress, +10 on acceptance, -1 out of order, -0.1 a step
``crm``      ``rm`` with counterfactual experience for every DFA state
``lpopl``    ``-0.1 + gamma * Phi(q') - Phi(q)``, ``Phi = -dist(q)``, +10 on acceptance
=========  =========================================================================

"Progress" (the DFA moves strictly closer to acceptance) and "out of order"
(no progress on a letter holding a subgoal proposition) are read off the DFA
(:func:`rlaf_learn.tasks.ground_truth.event_props`), never per environment.
Each reward is one function ``f(q, letter, q')`` of the DFA state and the
letter read (:class:`AutomatonRewards`), so it is the same on both routes:
the tabular one tabulates it by ``(q, label)`` (:meth:`TabularProduct.flat_table`),
the neural one applies it to replayed transitions
(:func:`~rlaf_learn.agents.replay.letter_reward`). It is keyed by the letter,
never by ``(q, q')``: ``q'`` is ``delta(q, letter)``.
"""

from __future__ import annotations

from collections.abc import Callable, Collection

import numpy as np

from rlaf_learn.agents.q_learning import RewardTable
from rlaf_learn.methods.base import Method, register_method
from rlaf_learn.tasks.ground_truth import event_props, known_reward_function
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec import DFA
from rlaf_spec.analysis import distances

__all__ = ["AutomatonRewards", "letter_table", "lpopl_table", "rm_table", "shaping_table"]

#: ``f(q, letter, q') -> reward``: an automaton reward.
LetterReward = Callable[[int, Collection[str], int], float]


class AutomatonRewards:
    """The baseline rewards of one DFA, each a function ``f(q, letter, q')``."""

    def __init__(self, dfa: DFA) -> None:
        self.dfa = dfa
        dist = distances(dfa)
        finite = [d for d in dist.values() if np.isfinite(d)]
        # A rejecting sink's potential: one below the lowest finite one.
        self.phi = {q: -(d if np.isfinite(d) else max(finite) + 1.0) for q, d in dist.items()}
        self.dist = dist
        self.subgoals, _ = event_props(dfa)

    def progress(self, q: int, q2: int) -> bool:
        """The DFA moved strictly closer to acceptance (from a non-accepting state)."""
        return q not in self.dfa.accepting and self.dist[q2] < self.dist[q]

    def accepts(self, q: int, q2: int) -> bool:
        """The step enters acceptance."""
        return q not in self.dfa.accepting and q2 in self.dfa.accepting

    def out_of_order(self, q: int, letter: Collection[str], q2: int) -> bool:
        """No progress on a letter holding a subgoal proposition."""
        return (q not in self.dfa.accepting and not self.progress(q, q2)
                and bool(self.subgoals.intersection(letter)))

    def shaping(self, q: int, letter: Collection[str], q2: int) -> float:
        """DFA reward shaping: +1 for a progress transition, -0.1 for any other."""
        return 1.0 if self.progress(q, q2) else -0.1

    def rm(self, q: int, letter: Collection[str], q2: int) -> float:
        """Reward machine: +5 progress, +10 entering acceptance (instead of +5), -1 out of
        order, and -0.1 on every step."""
        event = (10.0 if self.accepts(q, q2) else 5.0 if self.progress(q, q2)
                 else -1.0 if self.out_of_order(q, letter, q2) else 0.0)
        return -0.1 + event

    def lpopl(self, gamma: float) -> LetterReward:
        """Potential-based shaping with ``Phi(q) = -dist(q)``: ``-0.1 + gamma Phi(q') -
        Phi(q)``, +10 entering acceptance."""
        def reward(q: int, letter: Collection[str], q2: int) -> float:
            return (-0.1 + gamma * self.phi[q2] - self.phi[q]
                    + (10.0 if self.accepts(q, q2) else 0.0))
        return reward

    def known(self) -> LetterReward:
        """The ``known`` reward (:func:`~rlaf_learn.tasks.ground_truth.known_reward`)."""
        known = known_reward_function(self.dfa)
        return lambda q, letter, q2: known(q, letter)


def letter_table(product: TabularProduct, fn: LetterReward) -> RewardTable:
    """An automaton reward tabulated over the product (episodes end where it ends them)."""
    labels = product.model.label_sets
    r = np.array([[fn(q, labels[j], int(product.delta[q, j])) for j in range(len(labels))]
                  for q in range(product.dfa.states)], dtype=np.float64)
    return RewardTable.ending(product.flat_table(r.reshape(product.delta.shape)))


def shaping_table(product: TabularProduct) -> RewardTable:
    """DFA reward shaping (:meth:`AutomatonRewards.shaping`) as a table."""
    return letter_table(product, AutomatonRewards(product.dfa).shaping)


def rm_table(product: TabularProduct) -> RewardTable:
    """The reward machine (:meth:`AutomatonRewards.rm`) as a table."""
    return letter_table(product, AutomatonRewards(product.dfa).rm)


def lpopl_table(product: TabularProduct, gamma: float) -> RewardTable:
    """Potential-based shaping (:meth:`AutomatonRewards.lpopl`) as a table."""
    return letter_table(product, AutomatonRewards(product.dfa).lpopl(gamma))


class _AutomatonMethod(Method):
    """A method whose reward is a fixed automaton reward: the same on both routes."""

    neural = True

    @classmethod
    def automaton_reward(cls, dfa: DFA, gamma: float) -> LetterReward:
        raise NotImplementedError

    def start(self, rng: np.random.Generator) -> RewardTable:
        return letter_table(self.product, self.automaton_reward(self.product.dfa, self.gamma))


@register_method
class KnownMethod(_AutomatonMethod):
    """The hand-crafted ``known`` reward, the ground truth every method is judged by."""

    name = "known"
    summary = "hand-crafted: +3 subgoal, +9 goal, -1/-3 out of order, -0.1 a step"

    @classmethod
    def automaton_reward(cls, dfa: DFA, gamma: float) -> LetterReward:
        return AutomatonRewards(dfa).known()

    def start(self, rng: np.random.Generator) -> RewardTable:
        return RewardTable.ending(self.product.flat_reward)


@register_method
class ShapingMethod(_AutomatonMethod):
    """DFA reward shaping (:meth:`AutomatonRewards.shaping`)."""

    name = "shaping"
    summary = "DFA reward shaping: +1 a progress transition, -0.1 otherwise"

    @classmethod
    def automaton_reward(cls, dfa: DFA, gamma: float) -> LetterReward:
        return AutomatonRewards(dfa).shaping


@register_method
class RewardMachineMethod(_AutomatonMethod):
    """A reward machine over the DFA (:meth:`AutomatonRewards.rm`)."""

    name = "rm"
    summary = "reward machine: +5 progress, +10 acceptance, -1 out of order, -0.1 a step"

    @classmethod
    def automaton_reward(cls, dfa: DFA, gamma: float) -> LetterReward:
        return AutomatonRewards(dfa).rm


@register_method
class CounterfactualRewardMachineMethod(RewardMachineMethod):
    """CRM: the reward machine's reward, each transition replayed for every DFA state."""

    name = "crm"
    summary = "reward machine with counterfactual experience for every DFA state"
    counterfactual = True


@register_method
class LpoplMethod(_AutomatonMethod):
    """Potential-based shaping with minus the DFA distance (:meth:`AutomatonRewards.lpopl`)."""

    name = "lpopl"
    summary = "potential-based shaping, Phi = -DFA distance, -0.1 base, +10 acceptance"

    @classmethod
    def automaton_reward(cls, dfa: DFA, gamma: float) -> LetterReward:
        return AutomatonRewards(dfa).lpopl(gamma)
