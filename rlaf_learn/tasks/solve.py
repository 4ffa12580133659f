"""Exact planning on the product MDP of a discrete environment: optimal steps to acceptance.

The rlaf discrete environments are deterministic, so the fewest steps from a
product state to an accepting one is a shortest path in the product graph
(breadth-first search over :attr:`TabularProduct.flat_next`). ``rlaf solve``
prints it for the start state; tests and agents use :func:`steps_to_acceptance`
as the optimal value of every product state.

A stochastic model (an enumerated user env such as a slippery FrozenLake) has
no sure number of steps: there the search runs over the transitions of
positive probability (the fewest steps with which acceptance is *possible*),
and :func:`success_probability` gives what a policy can reach at best, the
largest probability of acceptance within the step limit (finite-horizon value
iteration), or that of a given greedy policy.

>>> import rlaf_learn
>>> solve("rlaf/IronSword-v0")
23
"""

from __future__ import annotations

import logging
import os

import numpy as np

from rlaf_learn.tasks.product import SpecLike, TabularProduct
from rlaf_learn.tasks.task import get_task, is_user_env
from rlaf_spec.errors import RlafError

__all__ = ["check_labels", "optimal_plan", "optimal_steps", "solve", "steps_to_acceptance",
           "success_probability"]

log = logging.getLogger(__name__)


def check_labels(product: TabularProduct, env_id: str, spec: SpecLike = None) -> None:
    """The spec and the env must speak about the same propositions.

    A proposition of the spec that the env never labels raises
    :class:`~rlaf_spec.errors.RlafError` naming it (the task could never see it
    true); one the env labels but the spec does not declare is only logged.
    """
    spec_props, env_props = set(product.dfa.props), set(product.model.props)
    where = os.fspath(spec) if isinstance(spec, str | os.PathLike) else "the default spec"
    missing = sorted(spec_props - env_props)
    if missing:
        raise RlafError(f"{where} uses {', '.join(missing)}, which {env_id} never labels "
                        f"(it labels {', '.join(sorted(env_props))}); rename the "
                        "propositions in the spec or pick the env the spec was written for")
    extra = sorted(env_props - spec_props)
    if extra:
        log.warning("%s labels %s, which %s does not declare: the task ignores them",
                    env_id, ", ".join(extra), where)


def optimal_steps(product: TabularProduct, start: tuple[int, int] | None = None) -> int | None:
    """Fewest steps from ``start`` (default: the initial product state) to acceptance.

    ``None`` when no accepting product state is reachable.
    """
    s0, q0 = product.initial if start is None else start
    n_q = product.n_dfa_states
    if product.accepting[q0]:
        return 0
    accepting = product.flat_accepting
    seen = np.zeros(product.n_env_states * n_q, dtype=bool)
    frontier = np.array([s0 * n_q + q0])
    seen[frontier] = True
    depth = 0
    while frontier.size:
        depth += 1
        nxt = np.unique(_successors(product, frontier))
        nxt = nxt[~seen[nxt]]
        if accepting[nxt].any():
            return depth
        seen[nxt] = True
        frontier = nxt[~product.flat_done[nxt]]  # sinks lead nowhere
    return None


def _successors(product: TabularProduct, flat: np.ndarray) -> np.ndarray:
    """The flat product states reachable in one step, with positive probability, from ``flat``."""
    if not product.stochastic:
        return product.flat_next[flat].ravel()
    return product.flat_outcomes[flat][product.flat_probs[flat] > 0]


def steps_to_acceptance(product: TabularProduct) -> np.ndarray:
    """``d[s, q]``: fewest steps from every product state to acceptance (``inf`` if none).

    Accepting product states are 0 (the episode ends there). For a stochastic
    model, the fewest steps with which acceptance is possible.
    """
    accepting = product.flat_accepting
    d = np.where(accepting, 0.0, np.inf)
    never: np.ndarray
    if product.stochastic:
        nxt = product.flat_outcomes.reshape(product.flat_outcomes.shape[0], -1)
        never = (product.flat_probs <= 0).reshape(nxt.shape)
    else:
        nxt, never = product.flat_next, np.zeros(product.flat_next.shape, dtype=bool)
    while True:
        new = np.where(accepting, 0.0,
                       np.minimum(d, 1.0 + np.where(never, np.inf, d[nxt]).min(axis=1)))
        if np.array_equal(new, d):
            return d.reshape(product.n_env_states, product.n_dfa_states)
        d = new


def optimal_plan(product: TabularProduct) -> list[int]:
    """An optimal action sequence from the initial product state ([] if none exists)."""
    d = steps_to_acceptance(product).ravel()
    s, q = product.initial
    p = s * product.n_dfa_states + q
    if not np.isfinite(d[p]):
        return []
    plan: list[int] = []
    while d[p] > 0:
        a = int(np.argmin(d[product.flat_next[p]]))
        plan.append(a)
        p = int(product.flat_next[p, a])
    return plan


def success_probability(product: TabularProduct, horizon: int,
                        q: np.ndarray | None = None) -> float:
    """Probability of acceptance within ``horizon`` steps from the initial product state.

    With ``q`` ``None``: the largest over all policies (backward induction, so
    the best policy may depend on the steps left); with a Q table ``(S*Q, A)``:
    under its greedy policy (first best action). Exact, by dynamic programming
    over the model's probabilities.

    >>> import rlaf_learn
    >>> p = TabularProduct.from_env("rlaf/IronSword-v0")
    >>> success_probability(p, 22), success_probability(p, 23)
    (0.0, 1.0)
    """
    accepting, done = product.flat_accepting, product.flat_done
    greedy = None if q is None else np.asarray(q).argmax(axis=1)
    v = accepting.astype(np.float64)
    rows = np.arange(v.size)
    for _ in range(horizon):
        ev = product.expected(v)  # (S*Q, A)
        best = ev.max(axis=1) if greedy is None else ev[rows, greedy]
        v = np.where(accepting, 1.0, np.where(done, 0.0, best))
    return float(v[product.flat_index(*product.initial)])


def solve(env_id: str, spec: SpecLike = None) -> int | None:
    """Optimal steps to acceptance from the start of a discrete registered env (or of a
    task registered with :func:`~rlaf_learn.tasks.task.register_task`).

    ``spec`` defaults to the env's shipped spec; an unknown or continuous id,
    or a spec over propositions the env never labels (:func:`check_labels`),
    raises :class:`~rlaf_spec.errors.RlafError`.
    """
    if is_user_env(env_id):  # a task registered by name (register_task)
        if spec is not None and not isinstance(spec, str | os.PathLike):
            raise RlafError(f"solve({env_id!r}, spec=...): give the spec as a .ltl path or "
                            "register the task with it")
        return optimal_steps(get_task(env_id, spec=os.fspath(spec) if spec else None)
                             .tabular_product())
    product = TabularProduct.from_env(env_id, spec)
    check_labels(product, env_id, spec)
    return optimal_steps(product)
