"""A replay buffer of product transitions whose rewards can be relabelled exactly.

The neural agents (DESIGN 5) learn from transitions ``(obs, q, a, obs', q')``
of the product MDP. The buffer stores each one with the *letter* the DFA read
(the labels of ``obs'``, as a bitmask over ``dfa.props``) and whether the
*environment* ended the episode, so that both things a method may change after
the fact can be recomputed from the stored data alone:

- the reward: :meth:`ReplayBuffer.relabel` recomputes every stored reward
  from a new reward function (after a reward-model update);
- the DFA state: :meth:`ReplayBuffer.expand` and
  ``sample(..., counterfactual=True)`` replay the same env move from other
  live DFA states ``q``, with ``q'' = delta(q, letter)``, the reward of that
  transition and its own end flag, as CRM does (Toro Icarte et al. 2022).

A buffer made with ``n_distances`` also stores, for each transition, the
distances of the user's distance function on both sides (``dist`` for
``obs``, ``next_dist`` for ``obs'``, one column per ``dfa.props``): they
belong to the env move, not to the DFA state, so a reward read off them
stays exact for every counterfactual copy.

What is a reward and what is a DFA step are functions passed in: a
:data:`RewardFn` maps a batch of :class:`Transitions` to rewards, and an
:class:`Automaton` steps DFA states on stored letters (:class:`DfaStepper`
does it for an :class:`rlaf_spec.DFA`, memoising one column per letter seen).
A transition's reward is computed when it is first read, not when it is added:
when a batch holds one whose reward is not computed yet, the rewards of all the
transitions added since are computed in one call of ``reward_fn``.
A potential-shaped reward (:class:`PotentialShaped`, ``base + gamma phi(s', q')
- phi(s, q)``: ``online``'s and the learned potentials) has its potential
computed once per stored env move and live DFA state, on both sides, and kept in
a table beside the buffer, so that the reward of a sampled batch, counterfactual
or not, is read off it: a learned potential's network sees each stored
transition once (and each again after a refit), not 2 x 256 rows each update.
Arrays are numpy, preallocated, and come out and back in through
:meth:`ReplayBuffer.arrays` / :meth:`ReplayBuffer.load_arrays` for exact
resume; the random draws come from the caller's generator.

>>> import rlaf_spec
>>> from gymnasium import spaces
>>> from rlaf_learn.agents.observations import obs_parts
>>> dfa = rlaf_spec.compile("seq(a, b)")
>>> steps = DfaStepper(dfa)
>>> buf = ReplayBuffer(10, obs_parts(spaces.Discrete(4)), (), np.int64, steps,
...                    letter_reward(dfa, lambda q, letter, q2: float(q2 in dfa.accepting)))
>>> a = encode_letter(dfa, {"a"})
>>> buf.add({"": 0}, 0, 1, {"": 1}, steps.step_one(0, a), a, False)
>>> buf.stored(np.array([0])).reward.tolist()   # its reward
[0.0]
>>> ex = buf.expand(np.array([0]))       # the move that read {a}, from each live DFA state
>>> ex.q.tolist(), ex.next_q.tolist(), ex.reward.tolist()
([0, 1], [1, 1], [0.0, 0.0])
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rlaf_learn.agents.observations import ObsParts
from rlaf_spec import DFA
from rlaf_spec.analysis import rejecting_sinks
from rlaf_spec.errors import RlafError

__all__ = ["Automaton", "DfaStepper", "PotentialShaped", "ReplayBuffer", "RewardFn",
           "Transitions", "decode_letter", "encode_letter", "letter_reward"]

#: Letters are bitmasks in an int64: bit i is ``dfa.props[i]``.
MAX_PROPS = 63


def encode_letter(dfa: DFA, letter: Collection[str]) -> int:
    """The bitmask of a letter: bit ``i`` set when ``dfa.props[i]`` holds (propositions
    outside ``dfa.props`` are ignored, as :meth:`rlaf_spec.DFA.step` ignores them).

    >>> import rlaf_spec
    >>> dfa = rlaf_spec.compile("seq(a, b)")
    >>> encode_letter(dfa, {"b"}), sorted(decode_letter(dfa, 3))
    (2, ['a', 'b'])
    """
    return sum(1 << i for i, p in enumerate(dfa.props) if p in letter)


def decode_letter(dfa: DFA, mask: int) -> frozenset[str]:
    """The letter of a bitmask (the inverse of :func:`encode_letter`)."""
    return frozenset(p for i, p in enumerate(dfa.props) if mask >> i & 1)


class Automaton(Protocol):
    """What the buffer needs of a DFA: its size, which states end an episode, a vector step."""

    @property
    def n_states(self) -> int: ...

    @property
    def done(self) -> np.ndarray:
        """``(Q,)`` bool: accepting or a rejecting sink (the episode ends on entering it)."""
        ...

    @property
    def live(self) -> np.ndarray:
        """The states that are not done, ascending: where counterfactual replay starts."""
        ...

    def step(self, q: np.ndarray, letters: np.ndarray) -> np.ndarray:
        """``delta(q[i], letters[i])`` for int64 arrays of DFA states and letter bitmasks."""
        ...


class DfaStepper:
    """An :class:`Automaton` for an :class:`rlaf_spec.DFA`, letters as bitmasks over its props.

    ``step`` looks up a table ``delta[q, column]`` with one column per distinct
    letter seen, filled on first sight by ``dfa.step`` (so a batch costs one
    ``np.unique`` and one gather, whatever the DFA).
    """

    def __init__(self, dfa: DFA) -> None:
        if len(dfa.props) > MAX_PROPS:
            raise RlafError(f"the neural agents store letters as {MAX_PROPS}-bit masks; this "
                            f"DFA has {len(dfa.props)} propositions")
        self.dfa = dfa
        accepting = np.zeros(dfa.states, dtype=bool)
        accepting[list(dfa.accepting)] = True
        sink = np.zeros(dfa.states, dtype=bool)
        sink[list(rejecting_sinks(dfa))] = True
        self.accepting = accepting
        self._done = accepting | sink
        self._live = np.flatnonzero(~self._done)
        self._column: dict[int, int] = {}
        self._table = np.zeros((dfa.states, 0), dtype=np.int64)

    @property
    def n_states(self) -> int:
        return self.dfa.states

    @property
    def done(self) -> np.ndarray:
        return self._done

    @property
    def live(self) -> np.ndarray:
        return self._live

    def columns(self, letters: np.ndarray) -> np.ndarray:
        """The table column of each letter bitmask, adding columns for new letters."""
        uniq, inverse = np.unique(letters, return_inverse=True)
        new = [int(m) for m in uniq.tolist() if m not in self._column]
        if new:
            letters_new = [decode_letter(self.dfa, m) for m in new]
            cols = [[self.dfa.step(q, x) for x in letters_new] for q in range(self.n_states)]
            for m in new:
                self._column[m] = len(self._column)
            self._table = np.concatenate([self._table, np.array(cols, dtype=np.int64)], axis=1)
        return np.array([self._column[int(m)] for m in uniq.tolist()], dtype=np.int64)[inverse]

    def step(self, q: np.ndarray, letters: np.ndarray) -> np.ndarray:
        cols = self.columns(np.asarray(letters))  # may grow the table: look it up after
        return self._table[np.asarray(q, dtype=np.int64), cols]

    def step_one(self, q: int, letter: int) -> int:
        """``delta(q, letter)`` for one DFA state and one letter bitmask."""
        col = self._column.get(letter)
        if col is None:
            col = int(self.columns(np.array([letter]))[0])
        return int(self._table[q, col])


@dataclass(frozen=True)
class Transitions:
    """A batch of product transitions, as stored or as relabelled from another DFA state.

    ``obs`` and ``next_obs`` map each part path (:class:`~rlaf_learn.agents.observations.Part`)
    to an array with the batch first; ``letter`` is the bitmask the DFA read on
    arriving in ``next_obs``; ``env_terminated`` says the environment itself
    ended the episode there; ``done`` is ``env_terminated`` or ``next_q`` done
    (no bootstrap); ``reward`` is filled in once a reward function has seen it.
    ``dist`` and ``next_dist`` are ``(batch, len(dfa.props))`` distances of the
    env states of ``obs`` and ``next_obs`` to each proposition, when the buffer
    stores them (a user's distance function), else ``None``.
    """

    obs: dict[str, np.ndarray]
    q: np.ndarray
    action: np.ndarray
    next_obs: dict[str, np.ndarray]
    next_q: np.ndarray
    letter: np.ndarray
    env_terminated: np.ndarray
    done: np.ndarray
    reward: np.ndarray
    dist: np.ndarray | None = None
    next_dist: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.q.size)


#: ``reward_fn(transitions) -> float array``, one reward per transition; it may read any
#: field but ``reward``.
RewardFn = Callable[[Transitions], np.ndarray]


@runtime_checkable
class PotentialShaped(Protocol):
    """A :data:`RewardFn` of the form ``base(t) + gamma phi(s', q') - phi(s, q)``, whose
    potential a buffer may compute once per stored move and DFA state and keep
    (:class:`rlaf_learn.feedback.potential.PotentialReward` is one)."""

    def __call__(self, t: Transitions) -> np.ndarray: ...

    def potential(self, obs: dict[str, np.ndarray], q: np.ndarray,
                  stored: np.ndarray | None) -> np.ndarray:
        """``phi`` of a batch of observations, DFA states and stored distances (or
        ``None``); 0 in done DFA states."""
        ...

    def shaped(self, t: Transitions, phi: np.ndarray, next_phi: np.ndarray) -> np.ndarray:
        """The rewards of ``t`` given ``phi(s, q)`` and ``phi(s', q')`` of each row."""
        ...


def letter_reward(dfa: DFA, fn: Callable[[int, frozenset[str], int], float]) -> RewardFn:
    """A :data:`RewardFn` from ``fn(q, letter, q')`` (an automaton reward), memoised by
    ``(q, letter)``: the form of every DFA baseline reward, keyed by the letter read,
    never by ``(q, q')``."""
    memo: dict[tuple[int, int], float] = {}

    def reward(t: Transitions) -> np.ndarray:
        out = np.empty(len(t))
        for i, (q, m, q2) in enumerate(zip(t.q.tolist(), t.letter.tolist(), t.next_q.tolist(),
                                           strict=True)):
            key = (q, m)
            if key not in memo:
                memo[key] = float(fn(q, decode_letter(dfa, m), q2))
            out[i] = memo[key]
        return out

    return reward


class ReplayBuffer:
    """A ring buffer of ``capacity`` product transitions over observation parts ``parts``.

    ``action_shape``/``action_dtype`` are those of one env action (``()`` and
    int64 for ``Discrete``). ``reward_fn`` gives the reward of every
    transition added and of every counterfactual one sampled; replace it
    with :meth:`relabel`. ``n_distances`` > 0: each transition also stores that many
    distances on each side (:attr:`Transitions.dist`), given to :meth:`add`.
    """

    def __init__(self, capacity: int, parts: ObsParts, action_shape: tuple[int, ...],
                 action_dtype: Any, automaton: Automaton, reward_fn: RewardFn,
                 n_distances: int = 0) -> None:
        if capacity < 1:
            raise ValueError(f"capacity={capacity} must be >= 1")
        if n_distances < 0:
            raise ValueError(f"n_distances={n_distances} must be >= 0")
        self.capacity, self.parts, self.automaton = capacity, parts, automaton
        n = capacity
        self.obs = {p.path: np.zeros((n, *p.shape), p.dtype) for p in parts.parts}
        self.next_obs = {p.path: np.zeros((n, *p.shape), p.dtype) for p in parts.parts}
        self.q = np.zeros(n, np.int64)
        self.next_q = np.zeros(n, np.int64)
        self.action = np.zeros((n, *action_shape), action_dtype)
        self.letter = np.zeros(n, np.int64)
        self.env_terminated = np.zeros(n, bool)
        self._reward = np.zeros(n, np.float64)
        self._pending = 0  # the newest transitions, whose reward is not computed yet
        # A potential-shaped reward's phi(obs, q) and phi(next_obs, q) of every stored move
        # for every DFA state (0 in done ones): rows for the slots filled so far, made on
        # the first such reward and grown with the buffer.
        self._phi = np.zeros((0, automaton.n_states), np.float64)
        self._next_phi = np.zeros_like(self._phi)
        self._use(reward_fn)
        self.dist = np.zeros((n, n_distances), np.float64) if n_distances else None
        self.next_dist = np.zeros((n, n_distances), np.float64) if n_distances else None
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    @property
    def reward(self) -> np.ndarray:
        """``(capacity,)``: the stored rewards, those of the newest transitions computed now."""
        self._flush()
        return self._reward

    def add(self, obs: dict[str, np.ndarray], q: int, action: Any, next_obs: dict[str, np.ndarray],
            next_q: int, letter: int, env_terminated: bool, dist: np.ndarray | None = None,
            next_dist: np.ndarray | None = None) -> None:
        """Store one transition (overwriting the oldest when full); its reward is computed
        when first read (module doc). ``dist``/``next_dist``: the distances of both sides,
        exactly when the buffer stores them."""
        i = self.pos
        if self.dist is not None and self.next_dist is not None:
            if dist is None or next_dist is None:
                raise ValueError("this buffer stores distances: add needs dist and next_dist")
            self.dist[i], self.next_dist[i] = dist, next_dist
        elif dist is not None or next_dist is not None:
            raise ValueError("this buffer stores no distances (made with n_distances=0)")
        for k, v in obs.items():
            self.obs[k][i] = v
        for k, v in next_obs.items():
            self.next_obs[k][i] = v
        self.q[i], self.next_q[i], self.action[i] = q, next_q, action
        self.letter[i], self.env_terminated[i] = letter, env_terminated
        self._reward[i] = np.nan
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self._pending = min(self._pending + 1, self.capacity)

    def _use(self, reward_fn: RewardFn) -> None:
        self.reward_fn = reward_fn
        self._shaped = reward_fn if isinstance(reward_fn, PotentialShaped) else None

    def _table_rows(self, n: int) -> None:
        """Grow the potential table to at least ``n`` rows (doubling, up to the capacity)."""
        have = self._phi.shape[0]
        if n > have:
            rows = min(self.capacity, max(n, 2 * have, 1024))
            grown = np.zeros((rows, self._phi.shape[1]), np.float64)
            grown_next = grown.copy()
            grown[:have], grown_next[:have] = self._phi, self._next_phi
            self._phi, self._next_phi = grown, grown_next

    def _pending_idx(self) -> np.ndarray:
        """The slots of the transitions whose reward is not computed yet, oldest first."""
        return (self.pos - self._pending + np.arange(self._pending)) % self.capacity

    def _potentials(self, idx: np.ndarray) -> None:
        """Fill the potential table's rows ``idx``: both sides, every live DFA state, in one
        call of the reward's potential."""
        assert self._shaped is not None
        if idx.size:
            self._table_rows(int(idx.max()) + 1)
        live = self.automaton.live
        rows, q = np.repeat(idx, live.size), np.tile(live, idx.size)
        dist = None if self.dist is None or self.next_dist is None else np.concatenate(
            [self.dist[rows], self.next_dist[rows]])
        phi = self._shaped.potential(
            {k: np.concatenate([v[rows], self.next_obs[k][rows]]) for k, v in self.obs.items()},
            np.concatenate([q, q]), dist)
        self._phi[rows, q], self._next_phi[rows, q] = phi[:rows.size], phi[rows.size:]

    def _rewards(self, t: Transitions, idx: np.ndarray) -> np.ndarray:
        """The rewards of ``t``, the moves stored at ``idx`` (from any DFA states); a
        potential-shaped reward reads the table, whose rows ``idx`` are filled."""
        if self._shaped is None:
            return np.asarray(self.reward_fn(t), dtype=np.float64)
        return np.asarray(self._shaped.shaped(t, self._phi[idx, t.q],
                                              self._next_phi[idx, t.next_q]), dtype=np.float64)

    def _compute(self, idx: np.ndarray) -> None:
        """Compute the stored rewards (and potentials) of the slots ``idx``."""
        if self._shaped is not None:
            self._potentials(idx)
        self._reward[idx] = self._rewards(self._view(idx, self.q[idx], self.next_q[idx]), idx)

    def _flush(self) -> None:
        """Compute the rewards not computed yet, in one call of the reward."""
        if self._pending:
            self._compute(self._pending_idx())
            self._pending = 0

    def _ready(self, idx: np.ndarray) -> None:
        """Make the rewards (and potentials) of the slots ``idx`` computed: all those not
        computed yet, in one call, if ``idx`` holds one of them (a uniform batch from a
        full buffer seldom does, so the newest moves are computed a few dozen at a time)."""
        if self._pending and bool(((self.pos - 1 - idx) % self.capacity < self._pending).any()):
            self._flush()

    def _view(self, idx: np.ndarray, q: np.ndarray, next_q: np.ndarray,
              reward: np.ndarray | None = None) -> Transitions:
        term = self.env_terminated[idx]
        return Transitions(
            {k: v[idx] for k, v in self.obs.items()}, q, self.action[idx],
            {k: v[idx] for k, v in self.next_obs.items()}, next_q, self.letter[idx], term,
            term | self.automaton.done[next_q],
            np.full(idx.size, np.nan) if reward is None else reward,
            None if self.dist is None else self.dist[idx],
            None if self.next_dist is None else self.next_dist[idx])

    def _relabelled(self, idx: np.ndarray, q: np.ndarray) -> Transitions:
        self._ready(idx)  # the potentials of those moves
        t = self._view(idx, q, self.automaton.step(q, self.letter[idx]))
        return replace(t, reward=self._rewards(t, idx))

    def stored(self, idx: np.ndarray, rewards: bool = True) -> Transitions:
        """The stored transitions at ``idx``, with their stored rewards (``rewards=False``:
        with NaN instead, computing none: a reader that needs only the moves then leaves
        the calls in which the rewards are computed as they would have been without it)."""
        idx = np.asarray(idx, dtype=np.int64)
        if not rewards:
            return self._view(idx, self.q[idx], self.next_q[idx])
        self._ready(idx)
        return self._view(idx, self.q[idx], self.next_q[idx], self._reward[idx])

    def expand(self, idx: np.ndarray) -> Transitions:
        """Each stored env move at ``idx`` replayed from every live DFA state.

        The result has ``len(idx) * len(live)`` transitions, ``idx`` major:
        ``q`` runs through :attr:`Automaton.live` for each index, ``next_q =
        delta(q, letter)``, with the reward ``reward_fn`` gives it.
        """
        idx = np.asarray(idx, dtype=np.int64)
        live = self.automaton.live
        return self._relabelled(np.repeat(idx, live.size), np.tile(live, idx.size))

    def sample(self, n: int, rng: np.random.Generator, counterfactual: bool = False
               ) -> Transitions:
        """``n`` transitions drawn uniformly with replacement.

        ``counterfactual``: each draw is a stored env move with a live DFA
        state drawn uniformly, the same distribution as a buffer holding every
        counterfactual copy of every move, without storing them.
        """
        if self.size == 0:
            raise ValueError("sample from an empty replay buffer")
        idx = rng.integers(0, self.size, n)
        if not counterfactual:
            return self.stored(idx)
        live = self.automaton.live
        return self._relabelled(idx, live[rng.integers(0, live.size, n)])

    def relabel(self, reward_fn: RewardFn | None = None, chunk: int = 65_536) -> None:
        """Use ``reward_fn`` from now on (if given) and recompute every stored reward."""
        if reward_fn is not None:
            self._use(reward_fn)
        if self._shaped is not None:  # rows of the potential's call: 2 x live states each
            chunk = max(1, chunk // (2 * self.automaton.live.size))
        for start in range(0, self.size, chunk):
            self._compute(np.arange(start, min(start + chunk, self.size)))
        self._pending = 0

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled part as named arrays (for a checkpoint; no pickle needed). Rewards not
        computed yet stay so (NaN, and their count), so that a resumed run computes them in
        the same calls as the uninterrupted one."""
        n = self.size
        out = {f"obs[{k}]": v[:n] for k, v in self.obs.items()}
        out |= {f"next_obs[{k}]": v[:n] for k, v in self.next_obs.items()}
        out |= {"q": self.q[:n], "next_q": self.next_q[:n], "action": self.action[:n],
                "letter": self.letter[:n], "env_terminated": self.env_terminated[:n],
                "reward": self._reward[:n], "pos": np.array(self.pos),
                "pending": np.array(self._pending)}
        if self.dist is not None and self.next_dist is not None:
            out |= {"dist": self.dist[:n], "next_dist": self.next_dist[:n]}
        if self._shaped is not None:
            out |= {"phi": self._phi[:n], "next_phi": self._next_phi[:n]}
        return out

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`arrays` gave (into this buffer's preallocated arrays)."""
        n = int(arrays["q"].shape[0])
        if n > self.capacity:
            raise ValueError(f"checkpoint holds {n} transitions; this buffer holds {self.capacity}")
        targets = ({f"obs[{k}]": v for k, v in self.obs.items()}
                   | {f"next_obs[{k}]": v for k, v in self.next_obs.items()}
                   | {"q": self.q, "next_q": self.next_q, "action": self.action,
                      "letter": self.letter, "env_terminated": self.env_terminated,
                      "reward": self._reward})
        if self.dist is not None and self.next_dist is not None:
            targets |= {"dist": self.dist, "next_dist": self.next_dist}
        elif "dist" in arrays:
            raise ValueError("checkpoint holds distances; this buffer stores none")
        missing = sorted(set(targets) - set(arrays))
        if missing:
            raise ValueError(f"checkpoint lacks replay arrays {', '.join(missing)}")
        for k, target in targets.items():
            if arrays[k].shape[1:] != target.shape[1:]:
                raise ValueError(f"replay array {k} of shape {arrays[k].shape}; expected "
                                 f"(n, {', '.join(map(str, target.shape[1:]))})")
            target[:n] = arrays[k]
        self.size, self.pos = n, int(arrays["pos"])
        # a checkpoint saved before rewards were computed lazily holds none pending
        self._pending = int(arrays["pending"]) if "pending" in arrays else 0
        if self._shaped is not None:
            if "phi" in arrays:
                self._table_rows(n)
                self._phi[:n], self._next_phi[:n] = arrays["phi"], arrays["next_phi"]
            else:  # saved before the buffer kept potentials: make them
                for start in range(0, n, 8192):
                    self._potentials(np.arange(start, min(start + 8192, n)))
