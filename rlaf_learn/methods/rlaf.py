"""The RLAF methods: a reward learned from the DFA's preferences (DESIGN 5).

=========  =========================================================================
``static``   reward learned once from coverage segments (DESIGN 5.1), then Q-learning
``dynamic``  rounds of start-state rollouts with the current policy, reward re-fitted
             on all preferences so far, Q-learning continued, until evaluation is stable
=========  =========================================================================

A learned reward goes to the agent through :func:`learned_table`, anchored so
that its maximum is 0 and its median -1 (with acceptance absorbing, DESIGN
5.1, an affine map with positive scale changes no policy's ranking; a
zero-initialised Q table is then optimistic, so the agent explores instead of
settling on the first loop it likes) and with the absorbing value of done
product states as their terminal value.

Both methods import torch (through :mod:`rlaf_learn.feedback.reward_model`)
only when they first fit, so that a run of a baseline never pays for it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from rlaf_learn.agents.q_learning import QLearner, RewardTable, absorbing_values
from rlaf_learn.envs.base import DISTANCES
from rlaf_learn.feedback.preferences import Preferences, preferences
from rlaf_learn.feedback.reward_config import PotentialConfig, RewardConfig, RewardDivergedError
from rlaf_learn.feedback.scoring import ScoreWeights, combined_scores, subtask_scores
from rlaf_learn.feedback.trajectories import Segments, concat, rollout_segments
from rlaf_learn.methods.base import Method, register_method
from rlaf_learn.settings import require_fields
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec.errors import RlafError

if TYPE_CHECKING:
    import torch

__all__ = ["DynamicSettings", "LearnedSettings", "StaticSettings", "check_distance",
           "learned_table", "stable"]


def learned_table(product: TabularProduct, table: np.ndarray, gamma: float,
                  visited: np.ndarray | None = None) -> tuple[RewardTable, float]:
    """A learned ``r[s, q, a]`` as the agent's :class:`RewardTable`, and the scale divided by.

    State-actions no training segment visited have no learned value; they get
    one the DFA justifies: the largest visited value in an accepting DFA state
    (every score ranks acceptance first), the smallest in a rejecting sink, and
    the median elsewhere (neither lure nor wall). The table is then mapped
    affinely so that its maximum is 0 and its median -1, and done product
    states are absorbing (:func:`~rlaf_learn.agents.q_learning.absorbing_values`).
    Under absorbing acceptance neither a shift nor a positive scale changes
    any policy's ranking; the fixed anchor keeps a zero-initialised Q table
    optimistic and keeps the units the same from one re-fit to the next, so
    the dynamic method's warm-started Q stays roughly right.
    """
    r = np.asarray(table, dtype=np.float64).reshape(-1, product.n_actions).copy()
    if not np.isfinite(r).all():
        raise RewardDivergedError("the learned reward has non-finite entries (the reward "
                                  "model diverged)")
    if visited is not None and visited.any():
        seen = np.asarray(visited).reshape(r.shape)
        q = np.broadcast_to(np.tile(np.arange(product.n_dfa_states),
                                    product.n_env_states)[:, None], r.shape)
        unseen = ~seen
        vals = r[seen]
        r[unseen] = np.median(vals)
        r[unseen & product.accepting[q]] = vals.max()
        r[unseen & product.sink[q]] = vals.min()
    top, mid = float(r.max()), float(np.median(r))
    scale = top - mid if top - mid > 1e-12 else 1.0
    r = (r - top) / scale
    return RewardTable(r, absorbing_values(product, r, gamma)), scale


@dataclass(frozen=True)
class LearnedSettings:
    """What every RLAF method shares: how its reward model is trained."""

    reward: RewardConfig = field(default_factory=RewardConfig, metadata={"prefix": "reward-"})
    """The reward model's training settings (flags --reward-lr, --reward-epochs, ...)."""
    potential: PotentialConfig = field(default_factory=PotentialConfig,
                                       metadata={"prefix": "potential-"})
    """The neural route's reward model, an MLP potential (flags --potential-hidden,
    --potential-lr, ...); its loss, margin and hold-out are the --reward-* ones."""
    distance: str | None = None
    """The subtask score's distance to the next subgoal: graph (shortest paths on the env's
    state graph), euclidean, manhattan (between positions, ignoring walls) or none; None:
    graph, which every discrete env's model gives."""

    def __post_init__(self) -> None:
        check_distance(self)

    def resolve(self, env_id: str, neural: bool = False) -> Any:
        return self if self.distance is not None else replace(self, distance="graph")

    @property
    def weights(self) -> ScoreWeights:
        """The subtask score's weights with this distance."""
        return ScoreWeights(distance=self.distance or "graph")


def check_distance(settings: Any) -> None:
    """The ``distance`` setting of ``settings`` must name one of DISTANCES (or be None)."""
    require_fields(settings, {"distance": (settings.distance is None
                                           or settings.distance in DISTANCES,
                                           "must be one of " + ", ".join(DISTANCES))})


#: Coverage segments ``static`` learns from where the default 3000 is not enough: with
#: 3000, static left 2 seeds in 10 looping on two of the larger grids; the mountain car
#: has 800 env states x 5 DFA states x 3 actions to cover.
SEGMENTS_BY_ENV: dict[str, int] = {
    "rlaf/MountainCarCollection-v0": 10_000,
    **{f"rlaf/{name}Student-v0": 10_000
       for name in ("IronSword", "DungeonQuest", "BlindCraftsman", "BuildingBridge")},
}


#: Coverage segments of ``static`` on the neural route: 1500 of 10 steps spend 15% of the
#: 100,000 env steps of its budget. The potential's return depends on a segment's ends
#: alone, so shorter segments give more ends for the same env steps: on
#: IronSwordContinuous the learned distance to the next subgoal was off by 0.7-2.2 steps
#: (by DFA state) with 1500 of 10, 1.5-4.5 with 500 of 30, 0.9-3.7 with 3000 of 5.
NEURAL_SEGMENTS = 1500

#: Per-route defaults of the settings that are None until resolved. ``dynamic`` on the
#: neural route keeps every window of a round (1,000 of 10 steps in 10,000 agent steps)
#: with 2 pairs each, and its first round is 1,000 coverage segments of 10 random steps
#: (10,000 env steps). With 300 windows of 4 pairs a round and a first round of the
#: agent's 1,000-step warm-up it had no greedy success in 100,000 env steps on Building
#: Bridge, Dungeon Quest or the warehouse (seed 0). With every window and a first round of
#: the agent's 10,000-step random warm-up (about 20 starts), over seeds 0-4, it was solved
#: in 0.68, 0.16 and 0.01 of the evaluations from 50,000 env steps on; with the coverage
#: segments 0.84, 0.51 and 0.38, its median first success 2-3x sooner (docs/results.md,
#: "Third runs" to "Fifth runs").
ROUTE_DEFAULTS: dict[str, dict[str, int]] = {
    "tabular": {"segment_length": 30, "round_length": 60, "round_steps": 51_200,
                "round_segments": 300, "round_pairs": 4, "first_round": 0},
    "neural": {"segment_length": 10, "round_length": 10, "round_steps": 10_000,
               "round_segments": 1_000, "round_pairs": 2, "first_round": 10_000},
}


def _route_defaults(settings: Any, neural: bool, names: tuple[str, ...]) -> Any:
    """``settings`` with those of ``names`` that are None set to their route's default."""
    table = ROUTE_DEFAULTS["neural" if neural else "tabular"]
    return replace(settings, **{n: table[n] for n in names if getattr(settings, n) is None})


def _resolved(settings: Any, name: str) -> int:
    """The value of a setting that is None until :meth:`resolve` fills it in."""
    value = getattr(settings, name)
    if value is None:
        raise ValueError(f"{type(settings).__name__}.{name} is None: resolve the settings "
                         "first (settings.resolve(env_id, neural=...))")
    return int(value)


@dataclass(frozen=True)
class StaticSettings(LearnedSettings):
    """Settings of ``static``."""

    n_segments: int | None = field(default=None, metadata={"flag": "--segments"})
    """Coverage segments the reward is learned from; None: 3000, or more on the larger
    envs (rlaf_learn.methods.rlaf.SEGMENTS_BY_ENV); NEURAL_SEGMENTS (1500) on the neural
    route."""
    segment_length: int | None = None
    """Steps per segment; None: 30 on the tabular route, 10 on the neural one."""
    pairs_per_segment: int = 10
    """Preference pairs drawn per segment."""
    replay_segments: bool = True
    """Neural route: the coverage segments' transitions also go into the agent's replay
    buffer (off-policy data whose env steps the clock has counted already). With TD3
    (docs/results.md, "Second runs" to "Fourth runs"): 14 of 15 runs ended at greedy
    success 1.00 with them (seeds 0-4 of Building Bridge, Dungeon Quest and the
    warehouse), 1 of 6 without (Dungeon Quest and the warehouse, seeds 0 and 1)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_fields(self, {
            "n_segments": (self.n_segments is None or 1 <= self.n_segments <= 10**8,
                           "must be in [1, 10**8]"),
            "segment_length": (self.segment_length is None
                               or 1 <= self.segment_length <= 100_000, "must be in [1, 100000]"),
            "pairs_per_segment": (1 <= self.pairs_per_segment <= 10_000,
                                  "must be in [1, 10000]"),
        })

    @property
    def length(self) -> int:
        """``segment_length``, resolved."""
        return _resolved(self, "segment_length")

    @property
    def data_steps(self) -> int:
        """Env steps of the coverage segments, at most (a segment may end early): what the
        method spends before the agent's first step, on either route."""
        return (self.n_segments or 0) * self.length

    def resolve(self, env_id: str, neural: bool = False) -> StaticSettings:
        done = _route_defaults(super().resolve(env_id, neural), neural, ("segment_length",))
        if done.n_segments is not None:
            return done
        return replace(done, n_segments=NEURAL_SEGMENTS if neural
                       else SEGMENTS_BY_ENV.get(env_id, 3000))


@dataclass(frozen=True)
class DynamicSettings(LearnedSettings):
    """Settings of ``dynamic``."""

    collect: Literal["own", "rollouts"] = "own"
    """Where a round's segments come from: the agent's own training episodes (their first
    round_length steps; no env step spent on reward data), or separate epsilon-greedy
    rollouts of the current policy (round_segments of them, counted as env steps)."""
    round_segments: int | None = None
    """Segments per round: on the tabular route the newest start-state segments of the
    agent's episodes (or rollouts), 300; on the neural one windows drawn uniformly from the
    round's, 1,000 (every window of a default round)."""
    round_length: int | None = None
    """Steps per segment; None: 60 on the tabular route, 10 on the neural one (windows of
    the agent's episodes)."""
    round_steps: int | None = None
    """Agent env steps of learning between rounds (rounded up to whole batches); None:
    51,200 on the tabular route, 10,000 on the neural one."""
    round_pairs: int | None = None
    """New preference pairs per segment of a round; None: 4 on the tabular route, 2 on the
    neural one."""
    first_round: int | None = None
    """Neural route: env steps of the first round, that of the untrained (uniformly random)
    policy, taken as ``static``'s segments are: ``first_round / round_length`` coverage
    segments of ``round_length`` random actions, ranked and fitted before the agent starts,
    their moves its first replay data (counted on the clock); None: 10,000. The tabular
    route has no first round of its own."""
    collect_epsilon: float | None = 0.3
    """Exploration of separate rollouts around the greedy policy (collect=rollouts); None:
    the agent's current epsilon. Rollouts too close to greedy are near-copies whose pairs
    mostly tie, and teach the reward model little."""
    patience: int = 3
    """Stop after this many stable round evaluations."""
    stop_success: float = 0.95
    """Success rate a round evaluation needs to count as stable."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_fields(self, {
            "collect": (self.collect in ("own", "rollouts"), "must be 'own' or 'rollouts'"),
            "round_segments": (self.round_segments is None
                               or 1 <= self.round_segments <= 10**7, "must be in [1, 10**7]"),
            "round_length": (self.round_length is None or 1 <= self.round_length <= 100_000,
                             "must be in [1, 100000]"),
            "round_steps": (self.round_steps is None or 1 <= self.round_steps <= 10**12,
                            "must be in [1, 10**12]"),
            "round_pairs": (self.round_pairs is None or 1 <= self.round_pairs <= 10_000,
                            "must be in [1, 10000]"),
            "first_round": (self.first_round is None or 0 <= self.first_round <= 10**12,
                            "must be in [0, 10**12]"),
            "collect_epsilon": (self.collect_epsilon is None
                                or 0.0 <= self.collect_epsilon <= 1.0, "must be in [0, 1]"),
            "patience": (self.patience >= 1, "must be >= 1"),
            "stop_success": (0.0 <= self.stop_success <= 1.0, "must be in [0, 1]"),
        })

    @property
    def length(self) -> int:
        """``round_length``, resolved."""
        return _resolved(self, "round_length")

    @property
    def every(self) -> int:
        """``round_steps``, resolved."""
        return _resolved(self, "round_steps")

    @property
    def segments(self) -> int:
        """``round_segments``, resolved."""
        return _resolved(self, "round_segments")

    @property
    def pairs(self) -> int:
        """``round_pairs``, resolved."""
        return _resolved(self, "round_pairs")

    @property
    def first(self) -> int:
        """``first_round``, resolved."""
        return _resolved(self, "first_round")

    def resolve(self, env_id: str, neural: bool = False) -> DynamicSettings:
        return _route_defaults(super().resolve(env_id, neural), neural,
                               ("round_length", "round_steps", "round_segments",
                                "round_pairs", "first_round"))


def stable(evals: list[dict[str, float]], patience: int, stop_success: float) -> bool:
    """Whether the last ``patience`` round evaluations succeed at least ``stop_success`` of
    the time with mean lengths within 2% of each other (``dynamic``'s stopping rule)."""
    last = [e for e in evals if e.get("round_end")][-patience:]
    if len(last) < patience or any(e["success_rate"] < stop_success for e in last):
        return False
    lengths = [e["mean_length"] for e in last]
    return max(lengths) <= 1.02 * min(lengths)


class _Learned(Method):
    """Shared by the RLAF methods: one reward model, its fit statistics."""

    learned = True
    settings: LearnedSettings

    def __init__(self, product: TabularProduct, settings: Any, *, gamma: float,
                 seed: int) -> None:
        super().__init__(product, settings, gamma=gamma, seed=seed)
        #: ``Q_dfa`` as ``(Q, L)`` for the combined score (the transfer methods); None:
        #: the subtask score alone.
        self.q_dfa: np.ndarray | None = None
        self.weights = self.settings.weights
        self.model: Any = None
        self.accuracy = math.nan
        self.scale = 1.0
        self.fits = 0

    def _fit(self, call: Callable[[], Any]) -> RewardTable:
        """Run a reward fit (torch is imported by the first) and export its table."""
        try:
            fit = call()
            self.model, self.accuracy = fit.model, float(fit.heldout_accuracy)
            self.fits += 1
            table, self.scale = learned_table(self.product, fit.table, self.gamma, fit.visited)
        except RewardDivergedError as exc:
            raise RlafError(f"{exc} (from the command line: a smaller --reward-lr; now "
                            f"{self.settings.reward.lr})") from None
        return table

    def score(self, segments: Segments) -> np.ndarray:
        """The DFA's score of each segment: subtask, or combined where ``q_dfa`` is set."""
        if self.q_dfa is None:
            return subtask_scores(self.product, segments, self.weights)
        return combined_scores(self.product, segments, self.q_dfa, self.weights)

    def info(self) -> dict[str, Any]:
        return {"heldout_accuracy": self.accuracy, "reward_fits": self.fits}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        js, arrays, tensors = super().state()
        js.update(accuracy=self.accuracy, scale=self.scale, fits=self.fits)
        if self.model is not None:
            tensors = {f"model.{k}": v for k, v in self.model.state_dict().items()}
        return js, arrays, tensors

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        super().load_state(js, arrays, tensors)
        self.accuracy, self.scale, self.fits = float(js["accuracy"]), float(js["scale"]), \
            int(js["fits"])
        if tensors:
            from rlaf_learn.feedback.reward_model import TableReward  # torch: only when used

            self.model = TableReward.for_product(self.product)
            self.model.load_state_dict({k[6:]: v for k, v in tensors.items()})


@register_method
class StaticMethod(_Learned):
    """RLAF, static: the reward is learned once from coverage segments, then Q-learning."""

    name = "static"
    summary = ("RLAF: reward learned once from random coverage segments ranked by the DFA, "
               "then Q-learning on it")
    Settings = StaticSettings
    settings: StaticSettings
    neural = True

    @classmethod
    def neural_learner(cls, product: Any, settings: Any, **kwargs: Any) -> Any:
        from rlaf_learn.methods.neural_learned import NeuralStatic  # torch: only when used

        return NeuralStatic(product, settings, **kwargs)

    def min_budget(self) -> int:
        return self.settings.data_steps

    def start(self, rng: np.random.Generator) -> RewardTable:
        t0 = time.perf_counter()
        from rlaf_learn.feedback.reward_model import learn_reward  # torch: only when used

        s = self.settings
        n = s.n_segments or 0
        table = self._fit(lambda: learn_reward(
            self.product, rng, n_segments=n, length=s.length,
            n_pairs=s.pairs_per_segment * n, config=s.reward, coverage=True,
            q_dfa=self.q_dfa, weights=self.weights,
            gamma=self.gamma, seed=self.seed)[0])
        self.env_steps += n * s.length
        self.reward_seconds += time.perf_counter() - t0
        return table


@register_method
class DynamicMethod(_Learned):
    """RLAF, dynamic: collect with the current policy, re-fit the reward, continue Q-learning.

    Each round takes ``round_segments`` start-state segments of
    ``round_length`` steps from the current policy: by default the first
    steps of the agent's own training episodes of the round (the paper's
    variant: the experience is free), else separate rollouts epsilon-greedy on
    the current Q (``collect="rollouts"``, counted as env steps). It labels new
    pairs among all segments so far, continues training the reward model on
    all pairs, and continues Q-learning for ``round_steps`` agent steps on the
    new table. The first round, with no reward learned yet, runs on a flat
    reward (every step worth the same), so its episodes are the exploring
    agent's. It stops once ``patience`` consecutive round evaluations succeed
    at least ``stop_success`` of the time with mean lengths within 2% of each
    other.

    An episode shorter than a segment (it reached acceptance or a sink) is
    padded with its last product state, acceptance and sinks being absorbing
    (DESIGN 5.1), and its last action repeated.
    """

    name = "dynamic"
    summary = ("RLAF: rounds of the current policy's episodes, reward re-fitted on all "
               "preferences so far, Q-learning continued until evaluation is stable")
    Settings = DynamicSettings
    settings: DynamicSettings
    neural = True

    @classmethod
    def neural_learner(cls, product: Any, settings: Any, **kwargs: Any) -> Any:
        from rlaf_learn.methods.neural_learned import NeuralDynamic  # torch: only when used

        return NeuralDynamic(product, settings, **kwargs)

    def __init__(self, product: TabularProduct, settings: Any, *, gamma: float,
                 seed: int) -> None:
        super().__init__(product, settings, gamma=gamma, seed=seed)
        self.round_steps = self.settings.every
        self.segments: Segments | None = None
        self.prefs: Preferences | None = None
        self.rounds = 0
        if self.settings.collect == "own":
            self.observer = self._observe
        t = self.settings.length
        self._s: np.ndarray | None = None  # (B, T+1) flat product states of each copy's
        self._a: np.ndarray | None = None  # (B, T) actions: its episode's first steps
        self._fill: np.ndarray | None = None  # (B,) steps recorded; T + 1 once emitted
        self._new: list[np.ndarray] = []  # this round's finished (T+1 + T) rows
        self._width = 2 * t + 1

    def min_budget(self) -> int:
        s = self.settings
        return s.segments * s.length if s.collect == "rollouts" else 0

    # ---- the agent's own episodes
    def _observe(self, p: np.ndarray, a: np.ndarray, p2: np.ndarray, end: np.ndarray) -> None:
        t = self.settings.length
        if self._s is None or self._s.shape[0] != p.size:
            self._s = np.zeros((p.size, t + 1), dtype=np.int64)
            self._a = np.zeros((p.size, t), dtype=np.int64)
            self._fill = np.zeros(p.size, dtype=np.int64)
        s, acts, fill = self._s, self._a, self._fill
        assert acts is not None and fill is not None
        rec = np.flatnonzero(fill < t)
        k = fill[rec]
        s[rec, k], acts[rec, k], s[rec, k + 1] = p[rec], a[rec], p2[rec]
        fill[rec] += 1
        full = rec[fill[rec] == t]
        short = rec[end[rec] & (fill[rec] < t)]
        for r in short:  # pad: the last state stays, the last action repeats
            n = int(fill[r])
            s[r, n + 1:] = s[r, n]
            acts[r, n:] = acts[r, n - 1]
        emit = np.concatenate([full, short])
        if emit.size:
            self._new.append(np.concatenate([s[emit], acts[emit]], axis=1))
            fill[emit] = t + 1
        fill[end] = 0

    def _own_segments(self) -> Segments | None:
        """The newest ``round_segments`` of this round's episode starts (then forgotten)."""
        rows = np.concatenate(self._new)[-self.settings.segments:] if self._new \
            else np.zeros((0, self._width), dtype=np.int64)
        self._new = []
        if rows.shape[0] == 0:
            return None
        t, n_q = self.settings.length, self.product.n_dfa_states
        flat = rows[:, :t + 1]
        return Segments.from_states(self.product, flat // n_q, flat % n_q, rows[:, t + 1:])

    # ---- rounds
    def _round(self, rng: np.random.Generator, new: Segments | None) -> RewardTable | None:
        if new is None:
            return None
        t0 = time.perf_counter()
        from rlaf_learn.feedback.reward_model import train_reward  # torch: only when used

        s = self.settings
        segments = new if self.segments is None else concat(self.segments, new)
        scores = self.score(segments)
        # New pairs are drawn among all segments so far, so old and new get compared.
        fresh = preferences(scores, s.pairs * new.n, rng)
        prefs = fresh if self.prefs is None else Preferences(
            *(np.concatenate([getattr(self.prefs, f), getattr(fresh, f)])
              for f in ("first", "second", "label")))
        self.segments, self.prefs = segments, prefs
        table = self._fit(lambda: train_reward(
            self.product, segments, prefs, s.reward, model=self.model, gamma=self.gamma,
            seed=self.seed * 1000 + self.rounds))
        self.rounds += 1
        self.reward_seconds += time.perf_counter() - t0
        return table

    def _rollouts(self, rng: np.random.Generator, policy: np.ndarray | None,
                  epsilon: float) -> Segments:
        s = self.settings
        self.env_steps += s.segments * s.length
        return rollout_segments(self.product, s.segments, s.length, rng,
                                policy=policy, coverage=False, epsilon=epsilon)

    def start(self, rng: np.random.Generator) -> RewardTable:
        if self.settings.collect == "own":
            flat = np.zeros(self.product.n_env_states * self.product.n_dfa_states
                            * self.product.n_actions)
            return learned_table(self.product, flat, self.gamma)[0]
        table = self._round(rng, self._rollouts(rng, None, 1.0))
        assert table is not None
        return table

    def update(self, learner: QLearner, rng: np.random.Generator) -> RewardTable | None:
        if self.settings.collect == "own":
            return self._round(rng, self._own_segments())
        p = self.product
        policy = learner.q.reshape(p.n_env_states, p.n_dfa_states, p.n_actions)
        eps = self.settings.collect_epsilon
        return self._round(rng, self._rollouts(rng, policy,
                                               learner.epsilon() if eps is None else eps))

    def finished(self, evals: list[dict[str, float]]) -> bool:
        return stable(evals, self.settings.patience, self.settings.stop_success)

    def info(self) -> dict[str, Any]:
        return {**super().info(), "rounds": self.rounds,
                "segments": 0 if self.segments is None else self.segments.n,
                "pairs": 0 if self.prefs is None else len(self.prefs)}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        js, arrays, tensors = super().state()
        js["rounds"] = self.rounds
        if self._s is not None:
            assert self._a is not None and self._fill is not None
            arrays.update({"own.s": self._s, "own.a": self._a, "own.fill": self._fill,
                           "own.new": (np.concatenate(self._new) if self._new else
                                       np.zeros((0, self._width), dtype=np.int64))})
        if self.segments is not None and self.prefs is not None:
            for f in ("states", "dfa_states", "actions", "label_ids"):
                arrays[f"segments.{f}"] = getattr(self.segments, f)
            for f in ("first", "second", "label"):
                arrays[f"prefs.{f}"] = getattr(self.prefs, f)
        return js, arrays, tensors

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        super().load_state(js, arrays, tensors)
        self.rounds = int(js["rounds"])
        if "own.s" in arrays:
            self._s, self._a = arrays["own.s"].copy(), arrays["own.a"].copy()
            self._fill = arrays["own.fill"].copy()
            new = np.asarray(arrays["own.new"], dtype=np.int64).reshape(-1, self._width)
            self._new = [new] if new.shape[0] else []
        if "segments.states" in arrays:
            self.segments = Segments(*(arrays[f"segments.{f}"] for f in
                                       ("states", "dfa_states", "actions", "label_ids")))
            self.prefs = Preferences(*(arrays[f"prefs.{f}"] for f in ("first", "second",
                                                                      "label")))
