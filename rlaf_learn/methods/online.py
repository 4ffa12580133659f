"""``online``: RLAF from the agent's own experience, with a learned potential (issue 10).

The reward model learns from windows of the Q-learner's own episodes, so no
env step is spent on separate data collection:

1. **Windows.** Every ``window`` steps of each parallel copy become one
   window of env states (an episode that ends early pads its window with its
   last state, as absorbing acceptance does in DESIGN 5.1).
2. **Relabelling.** The env part of a window is the same whatever the DFA
   state was; each window is replayed from every live DFA state (the DFA run
   recomputed on the window's labels, frozen once done), so one window gives
   ``|live Q|`` segments, most of them in DFA states the agent has not reached.
3. **Preferences.** Segments are scored by the subtask score (DESIGN 5) and
   random pairs ranked by the score, ties kept as ties.
4. **A potential.** The reward is a sparse base reward, ``-c`` a step until
   acceptance (entering a rejecting sink costs ``c / (1 - gamma)``: never
   arriving), plus ``gamma * phi(s', q') - phi(s, q)`` with ``phi = 0`` in
   done product states, so the optimal policy is the base reward's, fastest
   to acceptance, whatever ``phi`` is (Ng et al. 1999). A window's shaped
   return telescopes to ``gamma^T phi(end) - phi(start)`` (plus the base
   reward of its steps), so ``phi`` is fitted
   with the hinge loss of DESIGN 5 on those endpoint returns: full-batch Adam
   on the ``(S*Q,)`` table in numpy, no torch.
5. **Refits without restarts.** ``phi`` is refitted at growing intervals
   (``refit_steps``, then gaps of ``refit_growth`` times the steps so far)
   from a sample of the windows kept (the newest ``max_windows``); the
   Q-values the agent has already updated are shifted by the change of
   potential, ``Q += phi_old - phi_new``, since the shaped values are the
   unshaped ones minus ``phi``. Only those: shifting every entry would keep
   the unshaped values of the untried ones at the *first* potential for ever
   (shaped Q-learning is Q-learning initialised at ``phi``, Wiewiora 2003),
   and no refit would then change what the agent does.
6. **Counterfactual replay.** Each real transition updates Q for every live
   DFA state, as ``crm`` does, with the learned reward.

Before the first fit ``phi`` is read off the automaton and the subtask
score's own parts (``prior="value"``): minus the discounted cost of the steps
they predict to acceptance, the distance ``d(s, q)`` to the next subgoal and
then the env's typical gap between subgoals for each further DFA level. That
is the base reward's value if the prediction were exact, so shaped Q-values
of the predicted way are near 0; the agent's Q-table starts below that
(``q_init``), so it follows the potential rather than trying every untried
action everywhere first, which is what a zero-initialised table does under
a negative base reward. The windows then correct ``phi`` where experience
disagrees.

What each part is worth is measured in docs/results.md (the ablation of
``online``): the prior and ``q_init`` carry most of the gain over ``crm``;
refits at a small learning rate are within the seeds' spread, at a large one
they undo much of the prior.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from rlaf_learn.agents.q_learning import QLearner, RewardTable
from rlaf_learn.agents.replay import RewardFn
from rlaf_learn.feedback.potential import PotentialReward, levels_beyond, steps_value
from rlaf_learn.feedback.preferences import preferences
from rlaf_learn.feedback.scoring import (
    ScoreWeights,
    SubgoalDistance,
    endpoint_scores,
    resolved_weights,
    score_tables,
)
from rlaf_learn.methods.base import Method, register_method
from rlaf_learn.methods.rlaf import check_distance
from rlaf_learn.settings import require_fields
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec import DFA

if TYPE_CHECKING:
    import torch

__all__ = ["OnlineSettings", "fit_potential", "neural_potential", "relabel_windows",
           "shaped_table"]


@dataclass(frozen=True)
class OnlineSettings:
    """Settings of ``online``."""

    window: int = 30
    """Steps per window of the agent's experience (the preference segments)."""
    stride: int = 10
    """Each copy contributes a window (its last window steps) every stride steps."""
    refit_steps: int = 1024
    """Agent env steps to the first refit of the potential, and the shortest gap between
    refits (rounded up to whole batches)."""
    refit_growth: float = 0.25
    """Each gap between refits is at least this fraction of the agent steps so far (in
    whole refit_steps): refits are frequent while the potential is new and rare once the
    agent has converged, so a long budget costs a few dozen refits, not thousands."""
    pairs_per_window: int = 2
    """Preference pairs drawn per relabelled window at each refit."""
    max_windows: int = 20_000
    """Windows kept (the newest); older experience is dropped."""
    fit_windows: int = 2_000
    """Windows a refit learns from: a random sample of those kept (each relabelled from
    every live DFA state), so a refit costs the same late in a run as early."""
    relabel: bool = True
    """Replay each window from every live DFA state (else only from the state it had)."""
    correct_q: bool = True
    """Shift the Q-values already updated by the change of potential at each refit
    (Q += phi_old - phi_new); the untried ones start afresh from the new potential."""
    prior: Literal["value", "score", "level", "zero"] = "value"
    """The potential before the first fit: value (minus the discounted cost of the steps
    the subtask score's parts predict to acceptance: the distance d(s, q) to the next
    subgoal, then the env's typical gap between subgoals for each further DFA level), the
    subtask score of the state itself (w_s * level(q) - w_d * d(s, q), scaled), the DFA's
    progress level alone, or 0."""
    distance: str | None = None
    """The subtask score's distance to the next subgoal: graph, euclidean, manhattan or
    none (see static's --distance); None: graph."""
    shaping: Literal["potential", "arrival"] = "potential"
    """How the potential enters the reward: gamma * phi(s', q') - phi(s, q), which keeps the
    optimal policy; or phi(s', q') on arrival (an ablation: it does not)."""
    q_init: float = -20.0
    """The agent's Q-values before any update, relative to the potential: below 0, an
    untried action looks worse than one the potential predicts to be on a shortest way, so
    the agent follows the potential instead of trying every action everywhere first (with
    0, the -step_cost base reward makes every untried action look best)."""
    step_cost: float = 1.0
    """The base reward: -step_cost a step until acceptance, and a rejecting sink counts as
    never arriving; the learned potential is shaping on top of it."""
    margin: float = 1.0
    """Hinge margin on the endpoint returns of a strict pair."""
    fit_iterations: int = 50
    """Full-batch Adam steps per refit (the potential is warm-started)."""
    fit_lr: float = 0.05
    """Adam learning rate on the potential table: small, so that a refit corrects the prior
    where the windows disagree with it rather than replacing it (at 0.5 the refits undid
    much of what the prior gives; docs/results.md has the ablation)."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "window": (1 <= self.window <= 10_000, "must be in [1, 10000]"),
            "stride": (1 <= self.stride <= 10_000, "must be in [1, 10000]"),
            "refit_steps": (1 <= self.refit_steps <= 10**12, "must be in [1, 10**12]"),
            "pairs_per_window": (1 <= self.pairs_per_window <= 1000, "must be in [1, 1000]"),
            "max_windows": (1 <= self.max_windows <= 10**7, "must be in [1, 10**7]"),
            "fit_windows": (1 <= self.fit_windows <= 10**7, "must be in [1, 10**7]"),
            "refit_growth": (0 <= self.refit_growth <= 100, "must be in [0, 100]"),
            "shaping": (self.shaping in ("potential", "arrival"),
                        "must be 'potential' or 'arrival'"),
            "prior": (self.prior in ("value", "score", "level", "zero"),
                      "must be 'value', 'score', 'level' or 'zero'"),
            "step_cost": (0 < self.step_cost <= 1e6, "must be in (0, 1e6]"),
            "q_init": (-1e6 <= self.q_init <= 1e6, "must be in [-1e6, 1e6]"),
            "margin": (0 < self.margin <= 1e6, "must be in (0, 1e6]"),
            "fit_iterations": (0 <= self.fit_iterations <= 100_000,
                               "must be in [0, 100000]"),
            "fit_lr": (0 < self.fit_lr <= 100, "must be in (0, 100]"),
        })

        check_distance(self)

    def resolve(self, env_id: str, neural: bool = False) -> OnlineSettings:
        return self if self.distance is not None else replace(self, distance="graph")

    @property
    def weights(self) -> ScoreWeights:
        """The subtask score's weights with this distance."""
        return ScoreWeights(distance=self.distance or "graph")


def relabel_windows(product: TabularProduct, states: np.ndarray, start_q: np.ndarray
                    ) -> np.ndarray:
    """The DFA runs ``(N, T+1)`` of env-state windows ``states`` ``(N, T+1)`` from ``start_q``.

    Row ``i`` starts in DFA state ``start_q[i]`` (having read the labels of
    ``states[i, 0]``) and reads the labels of each later env state; a done
    DFA state (accepting or a sink) is absorbing, as in the product episodes.
    """
    labels = product.label_ids[states]
    q = np.empty(states.shape, dtype=np.int64)
    q[:, 0] = start_q
    done, delta = product.done, product.delta
    for t in range(1, states.shape[1]):
        prev = q[:, t - 1]
        q[:, t] = np.where(done[prev], prev, delta[prev, labels[:, t]])
    return q


def fit_potential(phi: np.ndarray, start: np.ndarray, end: np.ndarray, bonus: np.ndarray,
                  first: np.ndarray, second: np.ndarray, label: np.ndarray, discount: float,
                  free: np.ndarray, settings: OnlineSettings) -> np.ndarray:
    """Fit the potential table ``phi`` to ranked segments by the hinge loss (full-batch Adam).

    Segment ``i`` runs from flat product state ``start[i]`` to ``end[i]``; its
    shaped return is ``discount * phi[end] - phi[start] + bonus[i]``. Strict
    pairs (``label`` 1 or 0) must be separated by ``settings.margin``; only
    entries where ``free`` is true change. Returns the new table.
    """
    phi = phi.astype(np.float64).copy()
    strict = label != 0.5
    i, j = first[strict], second[strict]
    sign = np.where(label[strict] == 1.0, 1.0, -1.0)  # +1: i preferred
    if i.size == 0 or settings.fit_iterations == 0:
        return phi
    m, v = np.zeros_like(phi), np.zeros_like(phi)
    b1, b2, eps = 0.9, 0.999, 1e-8
    idx = np.concatenate([end[i], start[i], end[j], start[j]])
    for k in range(1, settings.fit_iterations + 1):
        ret = discount * phi[end] - phi[start] + bonus
        active = sign * (ret[i] - ret[j]) < settings.margin
        if not active.any():
            break
        g_pair = np.where(active, -sign, 0.0) / i.size  # dLoss / d(ret_i - ret_j)
        grad = np.bincount(idx, np.concatenate([g_pair * discount, -g_pair,
                                                -g_pair * discount, g_pair]),
                           minlength=phi.size)
        grad[~free] = 0.0
        m = b1 * m + (1 - b1) * grad
        v = b2 * v + (1 - b2) * grad * grad
        step = settings.fit_lr * (m / (1 - b1 ** k)) / (np.sqrt(v / (1 - b2 ** k)) + eps)
        phi -= np.where(free, step, 0.0)
    return phi


def shaped_table(product: TabularProduct, phi: np.ndarray, gamma: float,
                 step_cost: float, arrival: bool = False) -> RewardTable:
    """``-step_cost`` a step, ``-step_cost / (1 - gamma)`` entering a rejecting sink (never
    finishing), plus ``gamma phi(p') - phi(p)``; episodes end at done states.

    The base reward ranks policies by their time to acceptance (a sink counts
    as never arriving); with ``phi`` 0 on done product states the shaping
    keeps its optimal policies. ``arrival``: plus ``phi(p')`` instead (not a
    potential difference; an ablation).
    """
    nxt = product.flat_next
    live = ~product.flat_done[:, None]
    sink = (product.flat_done & ~product.flat_accepting)[nxt] & live
    base = -step_cost - np.where(sink, step_cost * gamma / (1.0 - gamma), 0.0)
    r = base + (phi[nxt] if arrival else gamma * phi[nxt] - phi[:, None])
    return RewardTable.ending(np.ascontiguousarray(np.where(live, r, 0.0), dtype=np.float64))


def neural_potential(dfa: DFA, env: Any, settings: OnlineSettings, gamma: float) -> RewardFn:
    """``online``'s reward for replayed transitions (the neural route): the base reward of
    :func:`shaped_table` plus ``gamma phi(s', q') - phi(s, q)``, with ``phi`` the value prior
    read off observations.

    ``phi(s, q)`` is minus the discounted cost of the steps predicted to acceptance: the
    env's distance of ``settings.distance`` (``env.obs_distances``, in steps; the
    continuous grids give ``graph``, shortest paths around obstacles, and ``euclidean``)
    from ``s`` to the nearest next subgoal of ``q``, then ``env.subgoal_gap()`` per
    further DFA level; 0 in done states.

    A user's env without ``obs_distances`` whose task has a distance function gives the
    distances stored with each transition (:attr:`Transitions.dist`, one column a
    ``dfa.props``), for ``distance="graph"`` (the default: the function replaces the
    graph distances, as on the tabular route). Its gap per further level is read off
    the same state: the mean of its distances to the subgoals of the live DFA states,
    at least 1, a stateless estimate (no running statistic), so ``phi`` stays a
    function of the state and the shaping keeps the optimal policy; specs of one level
    (``F goal``, ``!lava U goal``) never use it. Without distances (or with
    ``distance="none"``) the levels alone. The potential is not refitted on this
    route: on the tabular route refits added nothing measurable to the prior
    (docs/results.md, the ablation of ``online``).
    """
    c, g = settings.step_cost, gamma
    to_go = levels_beyond(dfa)
    kind = settings.distance or "graph"
    near = SubgoalDistance(dfa, env, kind)
    gap = float(env.subgoal_gap(kind)) if hasattr(env, "subgoal_gap") else 1.0
    # Every subgoal of a live state, for the per-state gap of the user's distances.
    all_goals = sorted({i for cols in near.goal_columns for i in cols})

    def phi(obs: dict[str, np.ndarray], q: np.ndarray, stored: np.ndarray | None
            ) -> np.ndarray:
        if near.uses_stored(stored):
            assert stored is not None
            own_gap = (np.maximum(stored[:, all_goals].mean(axis=1), 1.0) if all_goals
                       else np.ones(q.size))
            steps = own_gap * to_go[q] + near(obs, q, stored)
        else:
            steps = gap * to_go[q] + near(obs, q)
        return steps_value(steps, c, g)

    return PotentialReward(dfa, phi, c, g)


@register_method
class OnlineMethod(Method):
    """RLAF, online: a potential learned from the agent's own relabelled windows."""

    name = "online"
    summary = ("RLAF: potential learned from windows of the agent's own experience, "
               "relabelled for every DFA state; counterfactual Q-learning")
    Settings = OnlineSettings
    settings: OnlineSettings
    counterfactual = True
    learned = True
    neural = True

    @classmethod
    def neural_reward(cls, dfa: DFA, env: Any, settings: Any, gamma: float) -> RewardFn:
        """The value-prior potential (:func:`neural_potential`), not refitted."""
        return neural_potential(dfa, env, settings, gamma)

    def __init__(self, product: TabularProduct, settings: Any, *, gamma: float,
                 seed: int) -> None:
        super().__init__(product, settings, gamma=gamma, seed=seed)
        s = self.settings
        self.round_steps = s.refit_steps
        self.observer = self._observe
        self._free = ~product.flat_done
        self.phi = self._bounded(np.where(self._free, self._prior(), 0.0))
        self.q_init = s.q_init
        # A ring of the newest max_windows windows (env states) and their first DFA states.
        self._ring = np.zeros((s.max_windows, s.window + 1), dtype=np.int64)
        self._ring_q = np.zeros(s.max_windows, dtype=np.int64)
        self._written = 0  # windows ever written
        self._hist: np.ndarray | None = None  # (B, T+1) env states of each copy's window
        self._hist_q: np.ndarray | None = None  # (B, T+1) their DFA states
        self._fill: np.ndarray | None = None  # (B,) steps in each copy's window so far
        # Env state-actions the agent has taken: with counterfactual replay their Q-values
        # have been updated for every live DFA state.
        self.tried = np.zeros((product.n_env_states, product.n_actions), dtype=bool)
        self.fits = 0
        self.pairs = 0

    # ---- experience
    def _observe(self, p: np.ndarray, a: np.ndarray, p2: np.ndarray, end: np.ndarray) -> None:
        n_q, t_max, stride = self.product.n_dfa_states, self.settings.window, self.settings.stride
        if self._hist is None or self._hist.shape[0] != p.size:
            self._hist = np.zeros((p.size, t_max + 1), dtype=np.int64)
            self._hist_q = np.zeros((p.size, t_max + 1), dtype=np.int64)
            self._fill = np.zeros(p.size, dtype=np.int64)
        hist, fill, hist_q = self._hist, self._fill, self._hist_q
        assert fill is not None and hist_q is not None
        self.tried[p // n_q, a] = True
        fresh = fill == 0  # a new episode: its first state
        hist[fresh, -1] = p[fresh] // n_q
        hist_q[fresh, -1] = p[fresh] % n_q
        # Slide: the last window+1 env states of each copy's episode, newest last.
        hist[:, :-1] = hist[:, 1:]
        hist_q[:, :-1] = hist_q[:, 1:]
        hist[:, -1] = p2 // n_q
        hist_q[:, -1] = p2 % n_q
        fill += 1
        emit = (fill >= t_max) & ((fill - t_max) % stride == 0)
        rows = [hist[emit]]
        first_q = [hist_q[emit, 0]]
        # An episode that ends before filling a window gives a shorter one, padded with its
        # last state (absorbing, DESIGN 5.1).
        for r in np.flatnonzero(end & (fill < t_max)):
            k = int(fill[r])
            padded = np.concatenate([hist[r, t_max - k:], np.full(t_max - k, hist[r, -1])])
            rows.append(padded[None])
            first_q.append(hist_q[r, t_max - k:t_max - k + 1])
        fill[end] = 0
        new = np.concatenate(rows)
        if new.shape[0]:
            cap = self.settings.max_windows
            new, new_q = new[-cap:], np.concatenate(first_q)[-cap:]
            at = (self._written + np.arange(new.shape[0])) % cap
            self._ring[at], self._ring_q[at] = new, new_q
            self._written += new.shape[0]

    @property
    def windows(self) -> np.ndarray:
        """The windows kept, oldest first: ``(N, window + 1)`` env states."""
        return self._ring[self._order()]

    @property
    def window_q(self) -> np.ndarray:
        """The DFA state each kept window started in, oldest first."""
        return self._ring_q[self._order()]

    def _order(self) -> np.ndarray:
        cap = self.settings.max_windows
        if self._written <= cap:
            return np.arange(self._written)
        return (self._written + np.arange(cap)) % cap

    def round_end(self, agent_steps: int) -> int | None:
        """Refits at ``K``, then after gaps of ``max(K, growth * steps so far)`` in whole
        ``K`` (``K`` = :attr:`round_steps`)."""
        k = self.round_steps
        assert k is not None
        t = k
        while t <= agent_steps:
            t += k * max(1, int(self.settings.refit_growth * t) // k)
        return t

    # ---- the reward
    def _prior(self) -> np.ndarray:
        """The flat potential before any fit (:attr:`OnlineSettings.prior`), 0 at the top."""
        p, s = self.product, self.settings
        n_s, n_q = p.n_env_states, p.n_dfa_states
        if s.prior == "zero":
            return np.zeros(n_s * n_q)
        tables = score_tables(p, s.weights.distance)
        w = resolved_weights(p, s.weights)
        assert w.w_s is not None
        level = w.w_s * (tables.level - tables.level[p.accepting].max())
        if s.prior == "value":
            # Steps to acceptance as the score's parts predict them: to the next subgoal,
            # then one typical gap per further level; phi is minus their discounted cost,
            # the value of the base reward if the prediction were exact.
            to_go = np.maximum(tables.level[p.accepting].max() - tables.level - 1.0, 0.0)
            steps = tables.subgoal_distance.T + self._gap() * to_go[None, :]
            g = self.gamma
            return (-s.step_cost * (1.0 - g ** steps) / (1.0 - g)).reshape(n_s * n_q)
        if s.prior == "level":
            # Untried states look as far from their subgoal as any state can (the cap), so
            # that what experience shows is never worse than what it has not shown.
            return np.tile(level - w.w_d * tables.cap, n_s)
        # The score of the state itself: progress, less the distance to the next subgoal.
        return (level[None, :] - w.w_d * tables.subgoal_distance.T).reshape(n_s * n_q)

    def _gap(self) -> float:
        """The env's typical distance between subgoals: from a state where one proposition
        holds to the nearest state of another, averaged over the states and the pairs of
        propositions (with the distance setting; at least one step)."""
        model = self.product.model
        dist = model.distances_of(self.settings.weights.distance)
        gaps = []
        for p in model.props:
            at = model.holds(p)
            for p2 in model.props:
                d = dist[p2][at] if p2 != p and at.any() else np.zeros(0)
                d = d[np.isfinite(d)]
                if d.size:
                    gaps.append(float(d.mean()))
        return max(1.0, float(np.mean(gaps))) if gaps else 1.0

    def _bounded(self, phi: np.ndarray) -> np.ndarray:
        """``phi`` scaled into ``(1 - gamma) |phi| <= step_cost`` (half that for the score
        and level priors, whose scale is arbitrary).

        Discounting makes standing still worth ``(1 - gamma) |phi|`` under a
        negative potential; kept below the step cost, no step that makes no
        progress looks like a gain.
        """
        half = 1.0 if self.settings.prior == "value" else 0.5
        bound = half * self.settings.step_cost / (1.0 - self.gamma)
        top = float(np.abs(phi).max()) if phi.size else 0.0
        return phi * (bound / top) if top > bound else phi

    def _table(self) -> RewardTable:
        s = self.settings
        return shaped_table(self.product, self.phi, self.gamma, s.step_cost,
                            arrival=s.shaping == "arrival")

    def start(self, rng: np.random.Generator) -> RewardTable:
        return self._table()

    def _segments(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Env states and DFA runs of a sample of the windows, relabelled from every live
        DFA state."""
        p, order = self.product, self._order()
        if order.size > self.settings.fit_windows:
            order = np.sort(rng.choice(order, self.settings.fit_windows, replace=False))
        windows, window_q = self._ring[order], self._ring_q[order]
        if self.settings.relabel:
            live = np.flatnonzero(~p.done)
            states = np.repeat(windows, live.size, axis=0)
            start_q = np.tile(live, windows.shape[0])
        else:
            states, start_q = windows, window_q
        return states, relabel_windows(p, states, start_q)

    def window_scores(self, states: np.ndarray, dfa: np.ndarray) -> np.ndarray:
        """The DFA's score of each relabelled window (env states and DFA run, ``(N, T+1)``)."""
        return endpoint_scores(self.product, dfa[:, 0], dfa[:, -1], states[:, -1],
                               self.settings.weights)

    def update(self, learner: QLearner, rng: np.random.Generator) -> RewardTable | None:
        if min(self._written, self.settings.max_windows) < 2:
            return None
        t0 = time.perf_counter()
        p, s = self.product, self.settings
        states, dfa = self._segments(rng)
        scores = self.window_scores(states, dfa)
        prefs = preferences(scores, s.pairs_per_window * states.shape[0], rng)
        n_q = p.n_dfa_states
        start, end = states[:, 0] * n_q + dfa[:, 0], states[:, -1] * n_q + dfa[:, -1]
        # The base reward of each segment: -step_cost a step until done, never-arriving
        # for a sink (its shaping part telescopes to the endpoints).
        live = ~p.done[dfa[:, :-1]]
        disc = self.gamma ** np.arange(s.window)
        cost = -(live * disc).sum(axis=1) * s.step_cost
        t_sink = np.argmax(p.sink[dfa], axis=1)
        sunk = p.sink[dfa[:, -1]] & ~p.sink[dfa[:, 0]]
        bonus = cost - np.where(sunk, s.step_cost * self.gamma ** t_sink / (1 - self.gamma), 0.0)
        old = self.phi
        self.phi = self._bounded(fit_potential(old, start, end, bonus, prefs.first,
                                               prefs.second, prefs.label,
                                               self.gamma ** s.window, self._free, s))
        if s.correct_q:
            shift = np.where(np.repeat(self.tried, p.n_dfa_states, axis=0)
                             & self._free[:, None], (old - self.phi)[:, None], 0.0)
            learner.q += shift
        self.fits += 1
        self.pairs = len(prefs)
        self.reward_seconds += time.perf_counter() - t0
        return self._table()

    def info(self) -> dict[str, Any]:
        return {"reward_fits": self.fits, "windows": int(self._written),
                "pairs": self.pairs}

    # ---- checkpoints
    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        js, arrays, tensors = super().state()
        js.update(fits=self.fits, pairs=self.pairs, written=self._written)
        arrays.update(phi=self.phi, windows=self.windows, window_q=self.window_q,
                      tried=self.tried)
        if self._hist is not None:
            assert self._fill is not None and self._hist_q is not None
            arrays.update(hist=self._hist, hist_q=self._hist_q, fill=self._fill)
        return js, arrays, tensors

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        super().load_state(js, arrays, tensors)
        self.fits, self.pairs = int(js["fits"]), int(js["pairs"])
        self.phi = np.array(arrays["phi"], dtype=np.float64)
        windows = np.array(arrays["windows"], dtype=np.int64)
        n, cap = windows.shape[0], self.settings.max_windows
        if n > cap or windows.shape[1:] != self._ring.shape[1:]:
            raise ValueError("the checkpoint's windows do not fit the settings")
        self._ring[:n], self._ring_q[:n] = windows, arrays["window_q"]
        self._written = int(js["written"]) if "written" in js else n
        if self._written > cap:  # a full ring: the oldest first, as windows gave them
            self._ring = np.roll(self._ring, self._written % cap, axis=0)
            self._ring_q = np.roll(self._ring_q, self._written % cap)
        self.tried = np.array(arrays["tried"], dtype=bool)
        if "hist" in arrays:
            self._hist = np.array(arrays["hist"], dtype=np.int64)
            self._hist_q = np.array(arrays["hist_q"], dtype=np.int64)
            self._fill = np.array(arrays["fill"], dtype=np.int64)
