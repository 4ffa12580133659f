"""Vectorised tabular Q-learning on the product MDP of a discrete env and a DFA.

The agent of every discrete method (DESIGN 5): ``B`` copies of the product
MDP step at once through :attr:`TabularProduct.flat_next`, epsilon-greedy
with a linear decay, and finished copies reset automatically. What differs
between methods is only the :class:`RewardTable` they hand in, and whether
each real transition is replayed for every DFA state (``counterfactual``,
as CRM does).

Two of the traps of DESIGN 5.1 are handled here:

- *termination*: entering a done product state (accepting or a rejecting
  sink) ends the episode, and the TD target there is ``r + gamma *
  terminal_value[p']``. Known-reward methods use ``terminal_value = 0``; a
  learned reward uses :func:`absorbing_values`, the value of staying in that
  DFA state for ever under the learned reward, exactly the semantics of the
  training segments, so a positive learned reward cannot make "never
  finishing" optimal;
- *batching*: TD errors of repeated ``(state, action)`` pairs within one
  batch are averaged, not summed (summing diverged at ``lr = 0.5``).

>>> import rlaf_learn
>>> from rlaf_learn.tasks.product import TabularProduct
>>> p = TabularProduct.from_env("rlaf/IronSword-v0")
>>> cfg = QConfig(n_envs=64, epsilon_decay_steps=100_000, max_episode_steps=100)
>>> agent = QLearner(p, cfg, RewardTable.ending(p.flat_reward))
>>> rng = np.random.default_rng(0)
>>> _ = agent.run(150_000, rng)
>>> evaluate(p, agent.q, 10, 100, rng).mean_length
23.0
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rlaf_learn.settings import require_fields
from rlaf_learn.tasks.product import TabularProduct

#: Upper bound of any step count a user may give (a budget of 10**23 is a typo).
MAX_STEPS = 10**12
#: Upper bound of the parallel copies (each costs a row of every batch array).
MAX_COPIES = 1_000_000

__all__ = [
    "EpisodeBatch", "EvalResult", "Observer", "QConfig", "QLearner", "RewardTable",
    "TransitionPrior", "absorbing_values", "evaluate", "greedy_actions", "optimal_q",
]


@dataclass(frozen=True)
class QConfig:
    """Hyper-parameters of the vectorised Q-learner."""

    n_envs: int = field(default=64, metadata={"flag": "--envs"})
    """Parallel copies stepped at once (1 allowed); keep it equal for all methods of a
    comparison: more copies cost more env steps to learn but far less wall time (DESIGN
    5.1, trap 4)."""
    gamma: float = 0.99
    """Discount factor (also of the reward model's segment returns)."""
    lr: float = 0.5
    """Learning rate (the rlaf environments are deterministic, so a large one is safe; a
    stochastic env needs a smaller one, e.g. 0.1)."""
    epsilon_start: float = 1.0
    """Exploration rate at the first step."""
    epsilon_end: float = 0.05
    """Exploration rate after epsilon_decay_steps env steps (and from then on)."""
    epsilon_decay_steps: int = 300_000
    """Env steps (all copies together) over which epsilon decays linearly."""
    max_episode_steps: int | None = None
    """Step limit of an episode (truncation, bootstrapped, not terminal); None: the env's
    registered limit."""
    counterfactual: bool = False
    """Replay each real transition for every live DFA state with the method's reward (as
    crm always does)."""
    coverage_starts: bool = False
    """Reset finished copies to a random valid env state and live DFA state instead of
    the start state (evaluation always starts at the start state)."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "n_envs": (1 <= self.n_envs <= MAX_COPIES, f"must be in [1, {MAX_COPIES}]"),
            "gamma": (0.0 < self.gamma < 1.0, "must be in (0, 1)"),
            "lr": (0.0 < self.lr <= 1.0, "must be in (0, 1]"),
            "epsilon_start": (0.0 <= self.epsilon_start <= 1.0, "must be in [0, 1]"),
            "epsilon_end": (0.0 <= self.epsilon_end <= self.epsilon_start,
                            "must be in [0, epsilon_start]"),
            "epsilon_decay_steps": (self.epsilon_decay_steps >= 0, "must be >= 0"),
            "max_episode_steps": (self.max_episode_steps is None
                                  or 1 <= self.max_episode_steps <= MAX_STEPS,
                                  f"must be in [1, {MAX_STEPS}]"),
        })


@dataclass(frozen=True, eq=False)
class TransitionPrior:
    """The annealed TD target of the ``-plan`` transfer methods (DESIGN 5, transfer).

    The target of pair ``(p, a)`` reaching ``p' = (s', q')`` from DFA state ``q``
    becomes ``beta * value[q, L(s')] + (1 - beta) * (r + gamma * max Q(p'))`` with
    ``beta = rho ** count[q, L(s')]``, the number of earlier updates of that
    automaton transition (updates within one batch all see the count before it).
    ``key[pair]`` is the flat index ``q * L + L(s')`` of each pair; ``count`` is
    updated in place (the method that owns the prior checkpoints it).
    """

    value: np.ndarray
    count: np.ndarray
    key: np.ndarray
    rho: float

    @classmethod
    def for_product(cls, product: TabularProduct, value: np.ndarray, rho: float
                    ) -> TransitionPrior:
        """The prior of ``value[q, l]`` (``(Q, L)``, e.g. distilled ``Q_dfa``) on ``product``."""
        n_q, n_l = product.n_dfa_states, len(product.model.label_sets)
        value = np.asarray(value, dtype=np.float64)
        if value.shape != (n_q, n_l):
            raise ValueError(f"value has shape {value.shape}; expected (Q, L) = {(n_q, n_l)}")
        if not 0.0 <= rho <= 1.0:
            raise ValueError(f"rho={rho} must be in [0, 1]")
        q = np.tile(np.arange(n_q), product.n_env_states)[:, None]  # (S*Q, 1)
        key = q * n_l + product.label_ids[product.flat_next // n_q]  # (S*Q, A)
        return cls(value.reshape(-1), np.zeros(n_q * n_l, dtype=np.int64),
                   np.ascontiguousarray(key.reshape(-1)), float(rho))

    def beta(self, pair: np.ndarray) -> np.ndarray:
        """``rho ** n`` of the transition each pair fires."""
        return np.asarray(self.rho ** self.count[self.key[pair]], dtype=np.float64)

    def blend(self, pair: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The annealed target of each pair; counts the update."""
        k = self.key[pair]
        beta = self.beta(pair)
        np.add.at(self.count, k, 1)
        return np.asarray(beta * self.value[k] + (1.0 - beta) * target)


@dataclass(frozen=True)
class RewardTable:
    """What a method hands the Q-learner: a reward per product transition.

    ``reward[p, a]`` is the reward of action ``a`` in flat product state
    ``p = s * Q + q`` (shape ``(S*Q, A)``); ``terminal_value[p]`` the value of
    arriving in a done product state ``p`` (shape ``(S*Q,)``, read only where
    the product state is done); ``prior``, if any, anneals the TD target
    towards a teacher's transition values (:class:`TransitionPrior`).
    """

    reward: np.ndarray
    terminal_value: np.ndarray
    prior: TransitionPrior | None = None

    @classmethod
    def ending(cls, reward: np.ndarray) -> RewardTable:
        """Episodes end at done states with value 0 (the known-reward baselines)."""
        return cls(np.asarray(reward, dtype=np.float64), np.zeros(reward.shape[0]))


def absorbing_values(product: TabularProduct, reward: np.ndarray, gamma: float,
                     tol: float = 1e-8, max_iter: int = 100_000) -> np.ndarray:
    """``V[p]`` of every done product state when its DFA state is absorbing.

    The DFA state ``q`` of a done product state ``(s, q)`` is frozen and the
    agent goes on moving in the env, earning ``reward[s*Q + q, a]``: value
    iteration on that sub-MDP, one per done DFA state. Elsewhere 0.
    """
    n_q, n_s = product.n_dfa_states, product.n_env_states
    out = np.zeros(n_s * n_q)
    r = np.asarray(reward, dtype=np.float64).reshape(n_s, n_q, -1)
    for q in np.flatnonzero(product.done):
        rq = r[:, q, :]  # (S, A)
        v = np.zeros(n_s)
        for _ in range(max_iter):
            new = (rq + gamma * (v[product.env_outcomes] * product.env_probs).sum(-1)).max(axis=1)
            if np.max(np.abs(new - v)) < tol:
                v = new
                break
            v = new
        out[np.arange(n_s) * n_q + q] = v
    return out


def optimal_q(product: TabularProduct, table: RewardTable, gamma: float,
              tol: float = 1e-10, max_iter: int = 100_000) -> np.ndarray:
    """``Q*[p, a]`` of the product MDP under ``table`` by value iteration (reference solution).

    Done product states keep ``Q = 0``; arriving in one is worth
    ``table.terminal_value``, as in :class:`QLearner`.
    """
    done = product.flat_done
    q = np.zeros_like(table.reward)
    for _ in range(max_iter):
        v_next = product.expected(np.where(done, table.terminal_value, q.max(axis=1)))
        new = np.where(done[:, None], 0.0, table.reward + gamma * v_next)
        if np.max(np.abs(new - q)) < tol:
            return new
        q = new
    return q


def greedy_actions(values: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Argmax of each row of ``values`` ``(B, A)``, exact ties broken by ``noise``.

    ``noise`` is uniform in [0, 1) of the same shape (drawn by the caller, so
    that one draw can serve several decisions). Random tie-breaking matters:
    an untrained row is all zeros, and always taking action 0 there would make
    a half-trained policy look stuck.

    >>> greedy_actions(np.array([[0.0, 1.0, 1.0]]), np.array([[0.9, 0.1, 0.2]])).tolist()
    [2]
    """
    # Noise far below any meaningful Q difference decides exact ties only.
    return np.asarray((values + noise * 1e-9).argmax(axis=1))


#: What :meth:`QLearner.run` shows an observer each batch step: ``(p, a, p2, end)``.
Observer = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


@dataclass(frozen=True)
class EpisodeBatch:
    """Episodes that finished during :meth:`QLearner.run`, one entry each."""

    env_steps: np.ndarray
    """Cumulative env steps of the learner when the episode finished."""
    length: np.ndarray
    success: np.ndarray
    true_return: np.ndarray

    def __len__(self) -> int:
        return int(self.length.size)


@dataclass(frozen=True)
class EvalResult:
    """A greedy evaluation from the start state: per-episode arrays and their means."""

    success: np.ndarray
    length: np.ndarray
    true_return: np.ndarray

    @property
    def success_rate(self) -> float:
        return float(self.success.mean())

    @property
    def mean_length(self) -> float:
        return float(self.length.mean())

    @property
    def mean_true_return(self) -> float:
        return float(self.true_return.mean())


def evaluate(product: TabularProduct, q: np.ndarray, n_episodes: int, max_steps: int,
             rng: np.random.Generator, true_reward: np.ndarray | None = None) -> EvalResult:
    """Roll the greedy policy of ``q`` (``(S*Q, A)``) out ``n_episodes`` times at once.

    Episodes start in the initial product state and end on acceptance, a
    rejecting sink, or after ``max_steps``. Success means the DFA accepted;
    the true return sums ``true_reward`` (default: the ``known`` reward).
    """
    true_reward_given = true_reward is not None
    true_reward = product.flat_reward if true_reward is None else true_reward
    accepting = product.flat_accepting
    p = np.full(n_episodes, product.flat_index(*product.initial), dtype=np.int64)
    running = np.ones(n_episodes, dtype=bool)
    length = np.zeros(n_episodes, dtype=np.int64)
    ret = np.zeros(n_episodes)
    success = np.zeros(n_episodes, dtype=bool)
    for _ in range(max_steps):
        idx = np.flatnonzero(running)
        if idx.size == 0:
            break
        a = greedy_actions(q[p[idx]], rng.random((idx.size, q.shape[1])))
        p2 = product.sample_flat_next(p[idx], a, rng)
        ret[idx] += (true_reward[p[idx], a] if true_reward_given or not product.stochastic
                     else _letter_reward(product, p[idx], p2))
        p[idx] = p2
        length[idx] += 1
        success[idx] = accepting[p2]
        running[idx] = ~product.flat_done[p2]
    return EvalResult(success, length, ret)


def _letter_reward(product: TabularProduct, p: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """The ``known`` reward of the transitions ``p -> p2`` actually taken (a stochastic
    product's :attr:`~TabularProduct.flat_reward` is its expectation)."""
    n_q = product.n_dfa_states
    return np.asarray(product.reward[p % n_q, product.label_ids[p2 // n_q]])


class QLearner:
    """``B`` copies of the product MDP and one shared Q table, stepped together.

    :attr:`q` is ``(S*Q, A)``; the hot loop works on its flat view, indexed
    by ``pair = p * A + a``. Rows of done product states hold their terminal
    value (they are never updated). The mutable state (Q, the copies'
    positions, episode counters, ``env_steps``) is plain arrays, so
    :mod:`rlaf_learn.experiments.checkpoint` saves and restores it exactly:
    :meth:`arrays` and :meth:`load_arrays`.
    """

    def __init__(self, product: TabularProduct, config: QConfig, table: RewardTable) -> None:
        limit = config.max_episode_steps or product.max_episode_steps
        if limit is None:
            raise ValueError("no episode step limit: set QConfig.max_episode_steps, or build "
                             "the product from a registered env that has one")
        self.max_episode_steps: int = limit
        self.product, self.config = product, config
        b = config.n_envs
        self._n_q, self._n_a = product.n_dfa_states, product.n_actions
        self._n_p = product.n_env_states * self._n_q
        self._accepting = product.flat_accepting
        self._live_q = np.flatnonzero(~product.done)
        self._done = product.flat_done
        self._stochastic = product.stochastic
        self._next = (np.zeros(0, dtype=np.int64) if product.stochastic
                      else np.ascontiguousarray(product.flat_next).reshape(-1))
        self._true = np.ascontiguousarray(product.flat_reward, dtype=np.float64).reshape(-1)
        self._start = int(product.flat_index(*product.initial))
        self._index = np.arange(b * (self._live_q.size if config.counterfactual else 1))
        self.q = np.zeros((self._n_p, self._n_a))
        self.pos = np.full(b, self._start, dtype=np.int64)
        self.ep_length = np.zeros(b, dtype=np.int64)
        self.ep_return = np.zeros(b)
        self.env_steps = 0
        self.set_table(table)

    def epsilon(self, env_steps: int | None = None) -> float:
        """Exploration rate after ``env_steps`` (default: now), decaying linearly."""
        c = self.config
        t = self.env_steps if env_steps is None else env_steps
        frac = min(1.0, t / max(1, c.epsilon_decay_steps))
        return c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)

    def set_table(self, table: RewardTable) -> None:
        """Use a new reward (the dynamic method re-learns it); Q is kept as a warm start."""
        if table.reward.shape != (self._n_p, self._n_a):
            raise ValueError(f"reward table of shape {table.reward.shape}; expected "
                             f"{(self._n_p, self._n_a)} (S*Q, A)")
        self.table = table
        self._reward = np.ascontiguousarray(table.reward, dtype=np.float64).reshape(-1)
        # Done product states are never updated (copies reset on arrival and the
        # counterfactual replay skips done DFA states), so their rows can hold the
        # terminal value: the max over actions is then the bootstrap value
        # everywhere, with no branch in the hot loop.
        self.q[self._done] = table.terminal_value[self._done, None]

    def _starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if not self.config.coverage_starts:
            return np.full(n, self._start, dtype=np.int64)
        s, q = self.product.reset(n, rng, coverage=True)
        return np.asarray(self.product.flat_index(s, q), dtype=np.int64)

    def _update(self, pair: np.ndarray, nxt: np.ndarray | None = None) -> None:
        """One TD update of every ``pair = p * A + a``; repeats get their mean TD error.

        ``nxt``: the flat product states reached (default: the deterministic model's)."""
        flat = self.q.reshape(-1)
        rows = self.q.take(self._next[pair] if nxt is None else nxt, axis=0)
        if self._index.size < pair.size:
            self._index = np.arange(pair.size)
        # argmax then gather: numpy is much faster at that than at max over a short axis.
        v2 = rows[self._index[:pair.size], rows.argmax(axis=1)]
        target = self._reward[pair] + self.config.gamma * v2
        if self.table.prior is not None:
            target = self.table.prior.blend(pair, target)
        td = target - flat[pair]
        if pair.size == 1:
            flat[pair] += self.config.lr * td
            return
        if flat.size <= 64 * pair.size + 65_536:
            count = np.bincount(pair, minlength=flat.size)[pair]
        else:  # a big table: binary search in the sorted batch, cost independent of size
            srt = np.sort(pair)
            count = np.searchsorted(srt, pair, "right") - np.searchsorted(srt, pair, "left")
        np.add.at(flat, pair, (self.config.lr / count) * td)

    def run(self, env_steps: int, rng: np.random.Generator,
            observer: Observer | None = None) -> EpisodeBatch:
        """Step all copies until at least ``env_steps`` more env steps are done.

        Returns the episodes that finished meanwhile. Every batch step is
        ``n_envs`` env steps, so the count is rounded up to whole batches.
        ``observer(p, a, p2, end)``, if given, sees every batch step: the flat
        product states, the actions, the states reached and which copies'
        episodes ended there (before those copies are reset).
        """
        b, n_a, n_q = self.config.n_envs, self._n_a, self._n_q
        done, nxt, true_r = self._done, self._next, self._true
        max_len = self.max_episode_steps
        finished: list[tuple[np.ndarray, ...]] = []
        live = self._live_q
        for _ in range(-(-env_steps // b)):
            p = self.pos
            # One draw a step: tie-breaking noise for each action, explore?, random action.
            u = rng.random((b, n_a + 2))
            a = greedy_actions(self.q.take(p, axis=0), u[:, :n_a])
            explore = u[:, n_a] < self.epsilon()
            a[explore] = (u[explore, n_a + 1] * n_a).astype(np.int64)
            pair = p * n_a + a
            if self._stochastic:
                # One env outcome drawn per copy, shared by its counterfactual replays.
                s2 = self.product.sample_env_next(p // n_q, a, rng)
                lab2 = self.product.label_ids[s2]
                p2 = s2 * n_q + self.product.delta[p % n_q, lab2]
                if self.config.counterfactual:
                    base = (p - p % n_q) * n_a + a
                    cf_next = s2[:, None] * n_q + self.product.delta[live][:, lab2].T
                    self._update((base[:, None] + live[None, :] * n_a).ravel(),
                                 cf_next.ravel())
                else:
                    self._update(pair, p2)
                self.ep_return += self.product.reward[p % n_q, lab2]
            else:
                if self.config.counterfactual:
                    # The same env move from every live DFA state: (s, q') is flat
                    # index s * Q + q', and flat_next advances q' on the label reached.
                    base = (p - p % n_q) * n_a + a
                    self._update((base[:, None] + live[None, :] * n_a).ravel())
                else:
                    self._update(pair)
                p2 = nxt[pair]
                self.ep_return += true_r[pair]
            self.ep_length += 1
            self.env_steps += b
            end = done[p2] | (self.ep_length >= max_len)
            if observer is not None:
                observer(p, a, p2, end)
            if end.any():
                idx = np.flatnonzero(end)
                finished.append((np.full(idx.size, self.env_steps, dtype=np.int64),
                                 self.ep_length[idx].copy(), self._accepting[p2[idx]],
                                 self.ep_return[idx].copy()))
                p2[idx] = self._starts(idx.size, rng)
                self.ep_length[idx] = 0
                self.ep_return[idx] = 0.0
            self.pos = p2
        if not finished:
            return EpisodeBatch(np.zeros(0, np.int64), np.zeros(0, np.int64),
                                np.zeros(0, bool), np.zeros(0))
        return EpisodeBatch(*(np.concatenate(c) for c in zip(*finished, strict=True)))

    def arrays(self) -> dict[str, np.ndarray]:
        """The mutable state as named arrays (for checkpoints)."""
        return {"q": self.q, "pos": self.pos, "ep_length": self.ep_length,
                "ep_return": self.ep_return, "env_steps": np.array(self.env_steps)}

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`arrays` gave."""
        if arrays["q"].shape != self.q.shape or arrays["pos"].shape != self.pos.shape:
            raise ValueError("checkpoint does not match this product / number of copies")
        self.q = np.array(arrays["q"], dtype=np.float64)
        self.pos = np.array(arrays["pos"], dtype=np.int64)
        self.ep_length = np.array(arrays["ep_length"], dtype=np.int64)
        self.ep_return = np.array(arrays["ep_return"], dtype=np.float64)
        self.env_steps = int(arrays["env_steps"])
