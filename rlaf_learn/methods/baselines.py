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
(:attr:`TabularProduct.progress`, :func:`rlaf_learn.tasks.ground_truth.event_props`),
never per environment, and every reward is keyed by ``(q, label)``
(:meth:`TabularProduct.flat_table`), never by ``(q, q')``.
"""

from __future__ import annotations

import numpy as np

from rlaf_learn.agents.q_learning import RewardTable
from rlaf_learn.methods.base import Method, register_method
from rlaf_learn.tasks.ground_truth import event_props
from rlaf_learn.tasks.product import TabularProduct

__all__ = ["lpopl_table", "rm_table", "shaping_table"]


def _events(product: TabularProduct) -> tuple[np.ndarray, np.ndarray]:
    """``(accepts[q, l], out_of_order[q, l])`` read off the DFA."""
    acc = product.accepting
    accepts = ~acc[:, None] & acc[product.delta]
    subgoals, _ = event_props(product.dfa)
    has_subgoal = np.array([bool(lab & subgoals) for lab in product.model.label_sets])
    out_of_order = ~acc[:, None] & ~product.progress & has_subgoal[None, :]
    return accepts, out_of_order


def shaping_table(product: TabularProduct) -> RewardTable:
    """DFA reward shaping: +1 for a progress transition, -0.1 for any other."""
    return RewardTable.ending(product.flat_table(np.where(product.progress, 1.0, -0.1)))


def rm_table(product: TabularProduct) -> RewardTable:
    """Reward machine: +5 progress, +10 entering acceptance (instead of +5), -1 out of
    order, and -0.1 on every step."""
    accepts, out_of_order = _events(product)
    r = np.full(product.delta.shape, -0.1)
    r += np.where(accepts, 10.0, np.where(product.progress, 5.0, np.where(out_of_order, -1.0, 0)))
    return RewardTable.ending(product.flat_table(r))


def lpopl_table(product: TabularProduct, gamma: float) -> RewardTable:
    """Potential-based shaping with ``Phi(q) = -dist(q)``: ``-0.1 + gamma Phi(q') - Phi(q)``,
    +10 entering acceptance. A rejecting sink gets one below the lowest finite potential."""
    dist = product.dfa_distance
    finite = dist[np.isfinite(dist)]
    phi = -np.where(np.isfinite(dist), dist, finite.max() + 1.0)
    accepts, _ = _events(product)
    r = -0.1 + gamma * phi[product.delta] - phi[:, None] + np.where(accepts, 10.0, 0.0)
    return RewardTable.ending(product.flat_table(r))


@register_method
class KnownMethod(Method):
    """The hand-crafted ``known`` reward, the ground truth every method is judged by."""

    name = "known"
    summary = "hand-crafted: +3 subgoal, +9 goal, -1/-3 out of order, -0.1 a step"

    def start(self, rng: np.random.Generator) -> RewardTable:
        return RewardTable.ending(self.product.flat_reward)


@register_method
class ShapingMethod(Method):
    """DFA reward shaping (:func:`shaping_table`)."""

    name = "shaping"
    summary = "DFA reward shaping: +1 a progress transition, -0.1 otherwise"

    def start(self, rng: np.random.Generator) -> RewardTable:
        return shaping_table(self.product)


@register_method
class RewardMachineMethod(Method):
    """A reward machine over the DFA (:func:`rm_table`)."""

    name = "rm"
    summary = "reward machine: +5 progress, +10 acceptance, -1 out of order, -0.1 a step"

    def start(self, rng: np.random.Generator) -> RewardTable:
        return rm_table(self.product)


@register_method
class CounterfactualRewardMachineMethod(RewardMachineMethod):
    """CRM: the reward machine's reward, each transition replayed for every DFA state."""

    name = "crm"
    summary = "reward machine with counterfactual experience for every DFA state"
    counterfactual = True


@register_method
class LpoplMethod(Method):
    """Potential-based shaping with minus the DFA distance (:func:`lpopl_table`)."""

    name = "lpopl"
    summary = "potential-based shaping, Phi = -DFA distance, -0.1 base, +10 acceptance"

    def start(self, rng: np.random.Generator) -> RewardTable:
        return lpopl_table(self.product, self.gamma)
