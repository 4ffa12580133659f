"""The tabular route for a user's env: its reachable model, found by breadth-first search.

A small discrete environment whose state can be captured (by a user's
``state_key(env)``, or by the observation when the observation space is
``Discrete``) has a model that the tabular agents, every tabular method and the
exact planner can use. :func:`enumerate_model` finds it without knowing the
env: from the state after ``reset``, it steps a deep copy of the
(unwrapped) env for every action, keys the state reached, labels it with the
user's labeller, and goes on breadth-first until no new state appears.

- **Terminal states** (``terminated`` on arrival) are not expanded: every
  action keeps the env there, so they are absorbing in the product (the
  product episode ends there only if the DFA accepts or is in a sink; else
  the step limit truncates it).
- **Stochastic envs.** Each ``(state, action)`` is stepped on
  :data:`SAMPLES` copies whose ``np_random`` is reseeded differently; when the
  env offers gymnasium's transition table ``P`` (the toy-text envs:
  FrozenLake, CliffWalking, Taxi), its support and probabilities are used,
  and copies are stepped until every outcome of the table has been seen (to
  label it). An env that reaches different states from one ``(state,
  action)`` is stochastic; the model then carries the distribution
  (:class:`~rlaf_learn.envs.base.TabularModel` ``next_states``/``next_probs``),
  and without a ``P`` table the enumeration stops with an error rather than
  guessing probabilities from samples.
- **Bounded**: past ``max_states`` env states it stops with an error.
- **Observation as state**: with a ``Discrete`` observation and no state
  key, state ``s`` of the model is observation ``s`` (minus the space's
  ``start``), so the model's numbers are the env's; with a state key, states
  are numbered in the order found (the start state is 0).

The labels of a state must not depend on the way it was reached (the
labeller sees ``info`` too): two different label sets for one state key are
an error that asks for a finer state key.
"""

from __future__ import annotations

import copy
import logging
from collections import deque
from collections.abc import Callable, Hashable, Sequence
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlaf_learn.envs.base import TabularModel
from rlaf_spec.errors import RlafError

__all__ = ["DEFAULT_MAX_STATES", "SAMPLES", "enumerate_model"]

log = logging.getLogger(__name__)

#: Default size limit of an enumerated model (env states).
DEFAULT_MAX_STATES = 100_000
#: Copies stepped per (state, action), each with its own seed, to tell a stochastic env.
SAMPLES = 4
#: Most copies stepped to find every outcome a ``P`` table lists for one (state, action).
MAX_TRIES = 400
#: Largest model whose state features are one-hot vectors.
ONE_HOT_LIMIT = 2048

#: ``labeller(env, obs, info, where) -> frozenset`` (a checked labeller).
_Labeller = Callable[[gym.Env[Any, Any], Any, dict[str, Any], str], frozenset[str]]
NEURAL_HINT = "it needs the neural route (rlaf train --agent dqn or td3)"


def _p_table(env: gym.Env[Any, Any], n_obs: int, n_actions: int) -> Any:
    """gymnasium's toy-text transition table ``P[s][a] = [(prob, s2, r, done), ...]``."""
    table = getattr(env, "P", None)
    try:
        if table is not None and len(table) == n_obs and len(table[0]) == n_actions:
            return table
    except (TypeError, KeyError):
        pass
    return None


def enumerate_model(
    env: gym.Env[Any, Any],
    labeller: _Labeller,
    props: Sequence[str],
    *,
    state_key: Callable[[gym.Env[Any, Any]], Hashable] | None = None,
    distance: Callable[[gym.Env[Any, Any], str], float] | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    seed: int = 0,
    name: str = "the env",
) -> TabularModel:
    """The reachable model of ``env`` (see the module docstring), labelled by ``labeller``.

    ``props`` are the spec's propositions (the model's ``props``);
    ``distance(env, p)``, if given, replaces the graph distances of the model
    (what the subtask score reads). Errors (random start states, a continuous
    space without a state key, too many states, labels that depend on the
    path, stochastic transitions without a ``P`` table) are one
    :class:`RlafError` line.
    """
    base = env.unwrapped
    act = base.action_space
    if not isinstance(act, spaces.Discrete):
        raise RlafError(f"{name} has action space {act}; the tabular route needs Discrete "
                        f"actions: {NEURAL_HINT}")
    obs_space = base.observation_space
    by_obs = state_key is None
    if by_obs and not isinstance(obs_space, spaces.Discrete):
        raise RlafError(f"{name} has observation space {obs_space} and no --state-key: the "
                        "tabular route cannot tell its states apart; give --state-key "
                        "package.module:function (env -> hashable) for a small env, or "
                        f"{NEURAL_HINT}")
    n_a = int(act.n)

    def key_of(e: gym.Env[Any, Any], obs: Any) -> Hashable:
        if state_key is None:
            return int(obs) - int(obs_space.start)  # type: ignore[attr-defined]
        k = state_key(e)
        try:
            hash(k)
        except TypeError:
            raise RlafError(f"state key of {name} returned {k!r} (a {type(k).__name__}), "
                            "which is not hashable; return a tuple or a number") from None
        return k

    obs, info = base.reset(seed=seed)
    k0 = key_of(base, obs)
    for other in (seed + 1, seed + 2):
        c = copy.deepcopy(base)
        k = key_of(c, c.reset(seed=other)[0])
        if k != k0:
            raise RlafError(f"{name} starts in different states for different seeds ({k0!r} "
                            f"with seed {seed}, {k!r} with seed {other}); the tabular route "
                            f"needs one start state (fix it with --env-kwargs), or {NEURAL_HINT}")
    n_fixed = int(obs_space.n) if by_obs else None  # type: ignore[attr-defined]
    index: dict[Hashable, int] = {}
    names: dict[int, str] = {}  # how messages name state j: its key
    envs: dict[int, gym.Env[Any, Any]] = {}
    labels: dict[int, frozenset[str]] = {}
    terminal: dict[int, bool] = {}
    table = _p_table(base, n_fixed, n_a) if n_fixed is not None else None
    # The table never changes: copies share it (copying it made an 8x8 lake 5x slower).
    shared: dict[int, Any] = {} if table is None else {id(table): table}

    def visit(e: gym.Env[Any, Any], o: Any, inf: dict[str, Any], term: bool,
              how: str) -> int:
        k = key_of(e, o)
        j = index.get(k)
        if j is None:
            if len(index) >= max_states:
                raise RlafError(f"{name} has more than {max_states} reachable states; the "
                                "tabular route is for small envs: give a coarser "
                                f"--state-key, or {NEURAL_HINT}")
            j = index[k] = int(k) if by_obs else len(index)  # type: ignore[call-overload]
            names[j] = repr(k)
            envs[j], labels[j], terminal[j] = e, labeller(e, o, inf, how), term
            queue.append(j)
            return j
        lab = labeller(e, o, inf, how)
        if lab != labels[j]:
            raise RlafError(f"the labeller gives state {names[j]} two label sets, "
                            f"{_fmt(labels[j])} and {_fmt(lab)}{how}: the labels depend on "
                            "more than the state key; give a --state-key that captures it")
        if term != terminal[j]:
            raise RlafError(f"{name} ends the episode on arriving in state "
                            f"{names[j]} one way and not another{how}; the "
                            "tabular route needs states that end episodes whichever way they are "
                            "entered; give a finer --state-key")
        return j

    queue: deque[int] = deque()
    i0 = visit(base, obs, info, False, " at the start (after reset)")
    outcomes: dict[tuple[int, int], dict[int, float]] = {}
    while queue:
        i = queue.popleft()
        if terminal[i]:
            continue
        for a in range(n_a):
            action = int(act.start) + a
            how = f" after action {action} from state {names[i]}"
            expected: dict[int, float] | None = None
            if table is not None:
                expected = {}
                for prob, s2, *_ in table[i][action]:
                    if prob > 0:
                        j2 = int(s2) - int(obs_space.start)  # type: ignore[attr-defined]
                        expected[j2] = expected.get(j2, 0.0) + float(prob)
            seen: set[int] = set()
            for tries in range(MAX_TRIES):
                c = copy.deepcopy(envs[i], dict(shared))
                c.np_random = np.random.default_rng([seed, i, a, tries])
                o, _, term, _, inf = c.step(action)
                seen.add(visit(c, o, dict(inf), bool(term), how))
                if expected is None:
                    if tries + 1 >= SAMPLES:
                        break
                elif seen - set(expected) or len(seen) == len(expected):
                    break
            if expected is None:
                if len(seen) > 1:
                    raise RlafError(
                        f"{name} is stochastic: action {action} from state "
                        f"{names[i]} reached {len(seen)} different states in "
                        f"{SAMPLES} tries, and the env offers no transition table P to give "
                        "their probabilities; make it deterministic (--env-kwargs) or "
                        f"{NEURAL_HINT}")
                expected = {seen.pop(): 1.0}
            elif seen != set(expected):
                raise RlafError(f"{name}'s transition table P disagrees with its step "
                                f"function{how}: P lists states {sorted(expected)}, stepping "
                                f"{MAX_TRIES} copies reached {sorted(seen)}")
            outcomes[(i, a)] = expected
    if distance is not None:
        dists = {p: _distances(distance, p, envs, n_fixed or len(index), name)
                 for p in props}
    else:
        dists = None
    n = n_fixed if n_fixed is not None else len(index)
    return _build(props, n, n_a, i0, labels, outcomes, dists)


def _fmt(labels: frozenset[str]) -> str:
    return "{" + ", ".join(sorted(labels)) + "}"


def _distances(distance: Callable[[gym.Env[Any, Any], str], float], p: str,
               envs: dict[int, gym.Env[Any, Any]], n: int, name: str) -> np.ndarray:
    out = np.full(n, np.inf)
    for j, e in envs.items():
        try:
            d = float(distance(e, p))
        except Exception as exc:
            raise RlafError(f"the distance function of {name} raised {type(exc).__name__} "
                            f"for {p!r}: {exc}") from None
        if not (d >= 0):
            raise RlafError(f"the distance function of {name} returned {d} for {p!r}; "
                            "distances are >= 0 (inf where the proposition cannot hold)")
        out[j] = d
    return out


def _build(props: Sequence[str], n: int, n_a: int, i0: int, labels: dict[int, frozenset[str]],
           outcomes: dict[tuple[int, int], dict[int, float]],
           dists: dict[str, np.ndarray] | None) -> TabularModel:
    """The arrays of the model; unreached and terminal states loop on every action."""
    k = max((len(o) for o in outcomes.values()), default=1)
    nxt = np.repeat(np.arange(n, dtype=np.int64)[:, None, None], n_a, axis=1).repeat(k, axis=2)
    probs = np.zeros((n, n_a, k))
    probs[:, :, 0] = 1.0
    for (i, a), dist in outcomes.items():
        items = sorted(dist.items())
        nxt[i, a, :] = items[0][0]  # padding: an outcome of probability 0
        probs[i, a, :] = 0.0
        for slot, (j, p) in enumerate(items):
            nxt[i, a, slot], probs[i, a, slot] = j, p
    probs /= probs.sum(axis=2, keepdims=True)
    state_labels = [labels.get(j, frozenset()) for j in range(n)]
    features = _features(n)
    if k == 1:
        model = TabularModel.build(props, nxt[:, :, 0], state_labels, i0, features)
    else:
        # Reachability and graph distances over every outcome: the (S, A*K) support.
        model = TabularModel.build(props, nxt.reshape(n, -1), state_labels, i0, features)
        nxt.setflags(write=False)
        probs.setflags(write=False)
        model = replace(model, transitions=nxt, probs=probs)
    if dists is not None:
        for arr in dists.values():
            arr.setflags(write=False)
        model = replace(model, distances=dists)
    return model


def _features(n: int) -> np.ndarray:
    """State features for networks: one-hot up to :data:`ONE_HOT_LIMIT` states, else the
    scaled index (the tabular route itself never reads them)."""
    if n <= ONE_HOT_LIMIT:
        return np.eye(n, dtype=np.float32)
    return (np.arange(n, dtype=np.float32) / (n - 1))[:, None]
