"""The product MDP of an environment and a DFA: a gymnasium wrapper and a batched array form.

This is where environments meet automata (environments never import DFAs).
The trace is ``L(s0), L(s1), ...``: after ``reset`` the DFA has read
``L(s0)`` (product state ``(s0, delta(initial, L(s0)))``); each step reads the
labels of the state it arrives in. Episodes end (``terminated``) on
acceptance, on a rejecting sink, or when the environment ends them, and are
truncated at the step limit.

:class:`ProductWrapper` works with any gymnasium environment and any
labelling function, for example FrozenLake with labelled cells::

    env = ProductWrapper(gym.make("FrozenLake-v1"), rlaf_spec.compile("seq(gift, goal)"),
                         labeller=lambda obs, info: {5: {"gift"}, 15: {"goal"}}.get(obs, ()))

:class:`TabularProduct` is the same product as arrays for a discrete rlaf
environment, stepping a batch of ``B`` product states at once in numpy.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Collection
from functools import cached_property
from typing import Any, Literal, NamedTuple, overload

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlaf_learn.envs.base import TabularEnv, TabularModel
from rlaf_learn.envs.registry import ENVS, entry, spec_path
from rlaf_learn.tasks.ground_truth import KnownReward, known_reward_function, known_reward_table
from rlaf_spec import DFA, Spec, load_spec
from rlaf_spec.analysis import distances, rejecting_sinks
from rlaf_spec.errors import RlafError

__all__ = ["Labeller", "Observation", "ProductStep", "ProductWrapper", "STOCHASTIC_METHODS",
           "TabularProduct", "coverage_start", "resolve_dfa", "takes_random_start"]

#: The methods that train on a stochastic tabular model (a slippery FrozenLake): rewards
#: keyed by (p, a) are expectations over the next state, segments and Q-learning sample
#: it. ``online`` needs a deterministic model (its potential reads ``flat_next``).
STOCHASTIC_METHODS = ("known", "shaping", "rm", "crm", "lpopl", "static", "dynamic")

#: ``labeller(obs, info) -> the set of true propositions``.
Labeller = Callable[[Any, dict[str, Any]], Collection[str]]
SpecLike = DFA | Spec | str | os.PathLike[str] | None

log = logging.getLogger(__name__)


def coverage_start(dfa: DFA, q: int) -> dict[str, Any]:
    """The reset options of a coverage start (DESIGN 5.1) of a :class:`ProductWrapper`
    in DFA state ``q``: a random point of the env (``random_start``), the DFA state, and
    the subgoals ``q`` has achieved (``dist(initial) - dist(q)``), with which an env that
    keeps a state of its own matches it (the warehouse's job flags); envs that do not
    know the options ignore them."""
    d = distances(dfa)
    return {"random_start": True, "dfa_state": q, "subgoals_done": int(d[dfa.initial] - d[q])}


def _same_observation(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_observation(a[k], b[k]) for k in a)
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(map(_same_observation, a, b))
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    x, y = np.asarray(a), np.asarray(b)
    floats = x.dtype.kind in "fc" and y.dtype.kind in "fc"  # NaN where both have it is the same
    return bool(np.array_equal(x, y, equal_nan=floats))


def takes_random_start(env: gym.Env[Any, Any], seeds: Collection[int] = range(8)) -> bool:
    """Whether ``env.reset`` takes the ``random_start`` option of a coverage start: for some
    seed, ``reset(seed=k, options={"random_start": True})`` gives another observation than
    ``reset(seed=k)``. The rlaf envs take it; an env that does not know the option (its
    randomness, if any, the same with and without) does not. Resets ``env``."""
    for seed in seeds:
        moved, _ = env.reset(seed=seed, options={"random_start": True})
        own, _ = env.reset(seed=seed)
        if not _same_observation(moved, own):
            return True
    return False


def _info_labels(obs: Any, info: dict[str, Any]) -> Collection[str]:
    try:
        labels: Collection[str] = info["labels"]
        return labels
    except KeyError:
        raise RlafError("the environment puts no 'labels' in its info; pass "
                        "labeller=lambda obs, info: {...} to ProductWrapper") from None


def resolve_dfa(spec: SpecLike, env: gym.Env[Any, Any] | str | None = None) -> DFA:
    """A DFA from a DFA, a :class:`~rlaf_spec.Spec`, a ``.ltl`` path, or ``None``.

    ``None`` means the default spec of the registered rlaf environment ``env``
    (an id or an environment made by ``gym.make``).
    """
    if isinstance(spec, DFA):
        return spec
    if isinstance(spec, Spec):
        return spec.dfa
    if spec is not None:
        return load_spec(os.fspath(spec)).dfa
    env_id = env if isinstance(env, str) else getattr(getattr(env, "spec", None), "id", None)
    if env_id not in ENVS:
        raise RlafError(f"no default spec for {env_id or type(env).__name__}; pass spec= "
                        "(a DFA, a Spec or the path of a .ltl file)")
    return load_spec(spec_path(env_id)).dfa


#: Spaces gymnasium cannot flatten into a Box; the ``"flat"`` observation drops them.
UNFLATTENABLE = (spaces.Text, spaces.Graph, spaces.Sequence)


def flattenable(space: gym.Space[Any], path: str = "") -> tuple[gym.Space[Any] | None, list[str]]:
    """``space`` without its parts that gymnasium cannot flatten (``Text``, ``Graph``,
    ``Sequence``), and the names of the parts dropped (``None``: nothing is left).

    >>> keep, dropped = flattenable(spaces.Dict({"pos": spaces.Discrete(4),
    ...                                          "mission": spaces.Text(20)}))
    >>> list(keep.spaces), dropped
    (['pos'], ['mission (Text)'])
    """
    if isinstance(space, UNFLATTENABLE):
        return None, [f"{path or 'the observation'} ({type(space).__name__})"]
    if isinstance(space, spaces.Dict | spaces.Tuple):
        items = (space.spaces.items() if isinstance(space, spaces.Dict)
                 else enumerate(space.spaces))
        kept: dict[Any, gym.Space[Any]] = {}
        dropped: list[str] = []
        for key, sub in items:
            name = f"{path}.{key}" if path and isinstance(key, str) else (
                f"{path}[{key}]" if isinstance(key, int) else str(key))
            part, lost = flattenable(sub, name)
            dropped += lost
            if part is not None:
                kept[key] = part
        if not dropped:
            return space, []
        if not kept:
            return None, dropped
        if isinstance(space, spaces.Dict):
            return spaces.Dict(kept), dropped
        return spaces.Tuple(tuple(kept.values())), dropped
    return space, []


def _select(space: gym.Space[Any], kept: gym.Space[Any], obs: Any) -> Any:
    """The parts of ``obs`` (of ``space``) that ``kept`` (from :func:`flattenable`) keeps."""
    if kept is space:
        return obs
    if isinstance(space, spaces.Dict):
        assert isinstance(kept, spaces.Dict)
        return {k: _select(space[k], kept[k], obs[k]) for k in kept.spaces}
    assert isinstance(space, spaces.Tuple) and isinstance(kept, spaces.Tuple)
    parts = [i for i, sub in enumerate(space.spaces) if flattenable(sub)[0] is not None]
    return tuple(_select(space[i], k, obs[i]) for i, k in zip(parts, kept.spaces, strict=True))


#: How :class:`ProductWrapper` shows the DFA state beside the env observation.
Observation = Literal["auto", "pair", "flat", "dict"]


class ProductWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """``env x dfa``: observations carry the DFA state, episodes end on acceptance or a sink.

    ``observation``: ``"pair"`` gives ``Tuple(Discrete(S), Discrete(Q))`` for a
    discrete env (for tables); ``"flat"`` a ``Box``: the env observation
    flattened (for a :class:`TabularEnv` its feature vector) followed by the
    one-hot DFA state (for networks); ``"dict"`` ``{"env": obs, "dfa": q}``;
    ``"auto"`` is ``"pair"`` for discrete envs and ``"flat"`` otherwise.
    ``reward``: ``"known"`` (DESIGN 5, :mod:`rlaf_learn.tasks.ground_truth`),
    ``"env"`` (the environment's own), or ``f(q, letter, q_next) -> float``.
    ``info`` gains ``dfa_state``, ``progressed`` (the DFA moved strictly closer
    to acceptance), ``accepted``, ``rejected`` (a rejecting sink),
    ``known_reward`` and ``labels``. ``reset(options={"dfa_state": q})``
    starts in product state ``(s0, q)`` (``q`` taken as already having read
    ``L(s0)``); other options go to the environment.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        spec: SpecLike = None,
        labeller: Labeller | None = None,
        *,
        observation: Observation = "auto",
        reward: str | Callable[[int, frozenset[str], int], float] = "known",
        weights: KnownReward | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, spec=spec, labeller=labeller, observation=observation, reward=reward,
            weights=weights)
        gym.Wrapper.__init__(self, env)
        self.dfa = resolve_dfa(spec, env)
        self.labeller = labeller or _info_labels
        self._known = known_reward_function(self.dfa, weights)
        dist = distances(self.dfa)
        self._dist = [dist[q] for q in range(self.dfa.states)]
        self._sinks = rejecting_sinks(self.dfa)
        if not (callable(reward) or reward in ("known", "env")):
            raise ValueError(f"reward={reward!r}: expected 'known', 'env' or a function")
        self._reward = reward
        base = env.observation_space
        if observation == "auto":
            observation = "pair" if isinstance(base, spaces.Discrete) else "flat"
        n_q = self.dfa.states
        self._tabular = env.unwrapped if isinstance(env.unwrapped, TabularEnv) else None
        self._kept: gym.Space[Any] = base
        if observation == "pair":
            if not isinstance(base, spaces.Discrete):
                raise ValueError("observation='pair' needs a Discrete env observation; "
                                 "use 'flat' or 'dict'")
            self.observation_space = spaces.Tuple((base, spaces.Discrete(n_q)))
        elif observation == "flat":
            if self._tabular is not None:
                feats = self._tabular.model.features
                low, high = feats.min(axis=0), feats.max(axis=0)
            else:
                kept, dropped = flattenable(base)
                if kept is None:
                    raise RlafError(f"the observation space {base} has nothing gymnasium can "
                                    f"flatten ({', '.join(dropped)}); use observation='dict'")
                if dropped:
                    log.warning("the flat observation drops what gymnasium cannot flatten: %s",
                                ", ".join(dropped))
                self._kept = kept
                flat = spaces.flatten_space(kept)
                if not isinstance(flat, spaces.Box):
                    raise ValueError(f"cannot flatten {base} into a Box; use 'dict'")
                low, high = flat.low, flat.high
            self.observation_space = spaces.Box(
                np.concatenate([low, np.zeros(n_q)]).astype(np.float32),
                np.concatenate([high, np.ones(n_q)]).astype(np.float32), dtype=np.float32)
        elif observation == "dict":
            self.observation_space = spaces.Dict({"env": base, "dfa": spaces.Discrete(n_q)})
        else:
            raise ValueError(f"observation={observation!r}: expected auto, pair, flat or dict")
        self.observation_mode = observation
        self.dfa_state = self.dfa.initial

    def _observe(self, obs: Any) -> Any:
        q = self.dfa_state
        if self.observation_mode == "pair":
            return (int(obs), q)
        if self.observation_mode == "dict":
            return {"env": obs, "dfa": q}
        if self._tabular is not None:
            env_part = self._tabular.model.features[int(obs)]
        else:
            base = self.env.observation_space
            env_part = spaces.flatten(self._kept, _select(base, self._kept, obs))
        onehot = np.zeros(self.dfa.states, dtype=np.float32)
        onehot[q] = 1.0
        return np.concatenate([np.asarray(env_part, dtype=np.float32), onehot])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        options = dict(options or {})
        start_q = options.pop("dfa_state", None)
        obs, info = self.env.reset(seed=seed, options=options or None)
        letter = frozenset(self.labeller(obs, info))
        if start_q is None:
            self.dfa_state = self.dfa.step(self.dfa.initial, letter)
        elif 0 <= int(start_q) < self.dfa.states:
            self.dfa_state = int(start_q)
        else:
            raise ValueError(
                f"options['dfa_state']={start_q} is not a state 0..{self.dfa.states - 1}")
        info.update(labels=letter, dfa_state=self.dfa_state, progressed=False,
                    accepted=self.dfa_state in self.dfa.accepting,
                    rejected=self.dfa_state in self._sinks)
        return self._observe(obs), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        letter = frozenset(self.labeller(obs, info))
        q = self.dfa_state
        q2 = self.dfa_state = self.dfa.step(q, letter)
        known = self._known(q, letter)
        if self._reward == "known":
            reward = known
        elif self._reward == "env":
            reward = float(env_reward)
        else:
            reward = float(self._reward(q, letter, q2))  # type: ignore[operator]
        accepted, rejected = q2 in self.dfa.accepting, q2 in self._sinks
        info.update(labels=letter, dfa_state=q2, accepted=accepted, rejected=rejected,
                    progressed=q not in self.dfa.accepting and self._dist[q2] < self._dist[q],
                    known_reward=known, env_reward=env_reward)
        return (self._observe(obs), reward, bool(terminated or accepted or rejected),
                bool(truncated), info)


class ProductStep(NamedTuple):
    """What :meth:`TabularProduct.step` returns, one entry per product state of the batch."""

    states: np.ndarray
    dfa_states: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    progressed: np.ndarray


class TabularProduct:
    """The product of a discrete environment's :class:`TabularModel` and a DFA, as arrays.

    ``env_next[s, a]``, ``label_ids[s]``, ``delta[q, l]`` (the DFA on the
    env's label sets), ``reward[q, l]`` (the ``known`` reward, step cost
    included), ``progress[q, l]``, ``accepting[q]``, ``sink[q]``, ``done[q]``
    (accepting or sink), ``dfa_distance[q]``. The flat product index is
    ``s * n_dfa_states + q``; :attr:`flat_next` and :attr:`flat_reward` are
    ``(S*Q, A)`` tables over it.

    >>> import rlaf_learn
    >>> p = TabularProduct.from_env("rlaf/IronSword-v0")
    >>> s, q = p.reset(4)
    >>> out = p.step(s, q, np.array([0, 1, 2, 3]))
    >>> out.states.shape, out.rewards.dtype
    ((4,), dtype('float64'))
    """

    def __init__(self, model: TabularModel, dfa: DFA, weights: KnownReward | None = None,
                 max_episode_steps: int | None = None) -> None:
        self.model, self.dfa = model, dfa
        #: The env's episode step limit (from its gymnasium registration), if it has one.
        self.max_episode_steps = max_episode_steps
        #: Whether a (state, action) can lead to more than one env state (``model.probs``).
        self.stochastic = model.stochastic
        #: ``(S, A, K)``: the possible next env states and their probabilities (``K = 1``
        #: and probability 1 for a deterministic model).
        self.env_outcomes = (model.transitions if model.stochastic
                             else model.transitions[:, :, None])
        self.env_probs = (model.probs if model.probs is not None
                          else np.ones(self.env_outcomes.shape))
        self.label_ids = model.label_ids
        self.delta = np.array(dfa.step_table(model.label_sets), dtype=np.int64).reshape(
            dfa.states, len(model.label_sets))
        self.reward = known_reward_table(dfa, model.label_sets, weights)
        dist = distances(dfa)
        self.dfa_distance = np.array([dist[q] for q in range(dfa.states)], dtype=np.float64)
        self.accepting = np.zeros(dfa.states, dtype=bool)
        self.accepting[list(dfa.accepting)] = True
        self.sink = np.zeros(dfa.states, dtype=bool)
        self.sink[list(rejecting_sinks(dfa))] = True
        self.done = self.accepting | self.sink
        self.progress = ((self.dfa_distance[self.delta] < self.dfa_distance[:, None])
                         & ~self.accepting[:, None])
        s0 = model.initial
        self.initial = (s0, int(self.delta[dfa.initial, self.label_ids[s0]]))

    @classmethod
    def from_env(cls, env: str | gym.Env[Any, Any], spec: SpecLike = None,
                 weights: KnownReward | None = None) -> TabularProduct:
        """Build from a discrete rlaf env (an id or a made env) and its (default) spec."""
        if isinstance(env, str):
            if not entry(env).discrete:
                raise RlafError(f"{env} is continuous: it has no tabular model; discrete ids: "
                                + ", ".join(i for i, e in ENVS.items() if e.discrete))
            made = gym.make(env)
        else:
            made = env
        if not isinstance(made.unwrapped, TabularEnv):
            raise RlafError(f"{made} has no tabular model (not a TabularEnv)")
        limit = made.spec.max_episode_steps if made.spec is not None else None
        return cls(made.unwrapped.model, resolve_dfa(spec, env if isinstance(env, str) else made),
                   weights, limit)

    @property
    def env_next(self) -> np.ndarray:
        """``(S, A)``: the next env state of a deterministic model.

        A stochastic model has none: code that needs it raises a
        :class:`RlafError` naming the computation, instead of treating the env as
        deterministic; use :meth:`sample_env_next` or :meth:`expected`.
        """
        if self.stochastic:
            raise RlafError("this computation needs a deterministic env model, and this env "
                            "is stochastic (e.g. a slippery FrozenLake); the methods that train "
                            "on stochastic envs: " + ", ".join(STOCHASTIC_METHODS))
        return self.model.transitions

    def sample_env_next(self, states: np.ndarray, actions: np.ndarray,
                        rng: np.random.Generator | None) -> np.ndarray:
        """The next env states of ``(states, actions)``: drawn from ``rng`` if stochastic."""
        if not self.stochastic:
            return self.model.transitions[states, actions]
        if rng is None:
            raise ValueError("stepping a stochastic product needs rng, a numpy Generator")
        cum = self.env_probs[states, actions].cumsum(axis=-1)
        u = rng.random(np.shape(states))[..., None]
        k = np.minimum((u >= cum).sum(axis=-1), cum.shape[-1] - 1)
        return np.take_along_axis(self.env_outcomes[states, actions], k[..., None],
                                  axis=-1)[..., 0]

    def sample_flat_next(self, p: np.ndarray, actions: np.ndarray,
                         rng: np.random.Generator | None) -> np.ndarray:
        """The next flat product states of flat states ``p`` under ``actions``."""
        if not self.stochastic:
            return self.flat_next[p, actions]
        n_q = self.dfa.states
        s2 = self.sample_env_next(p // n_q, actions, rng)
        return s2 * n_q + self.delta[p % n_q, self.label_ids[s2]]

    @cached_property
    def flat_outcomes(self) -> np.ndarray:
        """``(S*Q, A, K)``: the possible next flat product states (probabilities:
        :attr:`flat_probs`)."""
        s2 = self.env_outcomes  # (S, A, K)
        q2 = self.delta[:, self.label_ids[s2]]  # (Q, S, A, K)
        n_q = self.dfa.states
        return (s2[None] * n_q + q2).transpose(1, 0, 2, 3).reshape(
            -1, self.n_actions, s2.shape[-1])

    @cached_property
    def flat_probs(self) -> np.ndarray:
        """``(S*Q, A, K)``: probabilities of :attr:`flat_outcomes`."""
        return np.repeat(self.env_probs, self.dfa.states, axis=0)

    def expected(self, values: np.ndarray) -> np.ndarray:
        """``E[values[p']]`` for every flat product state and action, ``(S*Q, A)``
        (``values`` over flat product states); for a deterministic model
        ``values[flat_next]``."""
        if not self.stochastic:
            return np.asarray(values)[self.flat_next]
        return (np.asarray(values)[self.flat_outcomes] * self.flat_probs).sum(axis=-1)

    @property
    def n_env_states(self) -> int:
        return self.model.n_states

    @property
    def n_dfa_states(self) -> int:
        return self.dfa.states

    @property
    def n_actions(self) -> int:
        return self.model.n_actions

    def reset(self, batch: int, rng: np.random.Generator | None = None,
              coverage: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``batch`` start product states: the initial one, or (``coverage``) a random
        reachable env state with a random DFA state that is neither accepting nor a sink."""
        if not coverage:
            return (np.full(batch, self.initial[0], dtype=np.int64),
                    np.full(batch, self.initial[1], dtype=np.int64))
        if rng is None:
            raise ValueError("coverage=True needs rng, a numpy Generator")
        live = np.flatnonzero(~self.done)
        return rng.choice(self.model.valid_states, batch), rng.choice(live, batch)

    def step(self, states: np.ndarray, dfa_states: np.ndarray, actions: np.ndarray,
             rng: np.random.Generator | None = None) -> ProductStep:
        """Step ``B`` product states at once (no auto-reset: the caller decides).

        A stochastic model draws the next env states from ``rng``.
        """
        s2 = self.sample_env_next(states, actions, rng)
        lab = self.label_ids[s2]
        return ProductStep(s2, self.delta[dfa_states, lab], self.reward[dfa_states, lab],
                           self.done[self.delta[dfa_states, lab]], self.progress[dfa_states, lab])

    @overload
    def flat_index(self, states: int, dfa_states: int) -> int: ...
    @overload
    def flat_index(self, states: np.ndarray, dfa_states: np.ndarray) -> np.ndarray: ...

    def flat_index(self, states: Any, dfa_states: Any) -> Any:
        """The flat product index ``s * Q + q`` (of ints or arrays)."""
        if isinstance(states, int | np.integer) and isinstance(dfa_states, int | np.integer):
            return int(states) * self.dfa.states + int(dfa_states)
        return np.asarray(states) * self.dfa.states + np.asarray(dfa_states)

    @cached_property
    def flat_next(self) -> np.ndarray:
        """``(S*Q, A)``: the flat index of the next product state."""
        s2 = self.env_next  # (S, A)
        q2 = self.delta[:, self.label_ids[s2]]  # (Q, S, A)
        return (s2[None] * self.dfa.states + q2).transpose(1, 0, 2).reshape(-1, self.n_actions)

    def flat_table(self, by_label: np.ndarray) -> np.ndarray:
        """A value keyed by ``(q, label id of s')``, ``(Q, L)``, as a flat ``(S*Q, A)`` table.

        Automaton rewards are keyed by the DFA state and the letter read, never
        by ``(q, q')`` (parallel edges would lose rewards). For a stochastic model
        it is the expected value over the next env state (Q-learning from sampled
        transitions needs only the expected reward).
        """
        r = (np.asarray(by_label)[:, self.label_ids[self.env_outcomes]]
             * self.env_probs[None]).sum(axis=-1)  # (Q, S, A)
        return np.ascontiguousarray(r.transpose(1, 0, 2).reshape(-1, self.n_actions),
                                    dtype=np.float64)

    @cached_property
    def flat_reward(self) -> np.ndarray:
        """``(S*Q, A)``: the ``known`` reward of each product transition."""
        return self.flat_table(self.reward)

    @cached_property
    def flat_accepting(self) -> np.ndarray:
        """``(S*Q,)``: the product state is accepting."""
        return np.tile(self.accepting, self.n_env_states)

    @cached_property
    def flat_done(self) -> np.ndarray:
        """``(S*Q,)``: the product state is accepting or a rejecting sink."""
        return np.tile(self.done, self.n_env_states)
