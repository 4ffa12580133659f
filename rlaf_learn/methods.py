"""The training methods of discrete tasks: where each one's reward comes from, and when it changes.

Every method trains the same agent (:class:`~rlaf_learn.q_learning.QLearner`)
through the same runner (:func:`rlaf_learn.train.train`); a method only says

- which :class:`~rlaf_learn.q_learning.RewardTable` the agent learns from
  (:meth:`Method.start`), spending env steps of its own if it collects data,
- whether it changes that table every ``round_steps`` agent steps
  (:meth:`Method.update`) and when it has seen enough (:meth:`Method.finished`),
- whether each real transition is replayed for every DFA state
  (``counterfactual``).

Methods are looked up by name in :data:`METHODS`; :func:`register_method`
adds one without touching the runner. The names are the CLI's ``--method``
values (DESIGN 5):

=========  =========================================================================
``static``   RLAF: reward learned once from coverage segments (DESIGN 5.1), then Q-learning
``dynamic``  RLAF: rounds of start-state rollouts with the current policy, reward re-fitted
             on all preferences so far, Q-learning continued, until evaluation is stable
``known``    the hand-crafted ``known`` reward (:mod:`rlaf_learn.ground_truth`)
``shaping``  +1 a progress transition, -0.1 otherwise
``rm``       reward machine: +5 progress, +10 on acceptance, -1 out of order, -0.1 a step
``crm``      ``rm`` with counterfactual experience for every DFA state
``lpopl``    ``-0.1 + gamma * Phi(q') - Phi(q)``, ``Phi = -dist(q)``, +10 on acceptance
=========  =========================================================================

"Progress" (the DFA moves strictly closer to acceptance) and "out of order"
(no progress on a letter holding a subgoal proposition) are read off the DFA
(:attr:`TabularProduct.progress`, :func:`rlaf_learn.ground_truth.event_props`),
never per environment, and all automaton rewards are keyed by ``(q, label)``,
never by ``(q, q')``.

A learned reward goes to the agent through :func:`learned_table`, anchored so
that its maximum is 0 and its median -1 (with acceptance absorbing, DESIGN
5.1, an affine map with positive scale changes no policy's ranking; a
zero-initialised Q table is then optimistic, so the agent explores instead of
settling on the first loop it likes) and with the absorbing value of done
product states as their terminal value.
"""

from __future__ import annotations

import csv
import difflib
import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rlaf_learn.ground_truth import event_props
from rlaf_learn.product import TabularProduct
from rlaf_learn.q_learning import EpisodeBatch, QLearner, RewardTable, absorbing_values
from rlaf_spec.errors import RlafError

if TYPE_CHECKING:
    import torch

    from rlaf_learn.train import TrainConfig

__all__ = [
    "METHODS", "EpisodeLog", "Method", "get_method", "learned_table", "lpopl_table",
    "register_method", "rm_table", "shaping_table",
]


# ----------------------------------------------------------------------------- rewards

def _expand(product: TabularProduct, r_ql: np.ndarray) -> np.ndarray:
    """A reward keyed by ``(q, label of s')`` as a flat ``(S*Q, A)`` table."""
    r = r_ql[:, product.label_ids[product.env_next]]  # (Q, S, A)
    return np.ascontiguousarray(r.transpose(1, 0, 2).reshape(-1, product.n_actions),
                                dtype=np.float64)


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
    return RewardTable.ending(_expand(product, np.where(product.progress, 1.0, -0.1)))


def rm_table(product: TabularProduct) -> RewardTable:
    """Reward machine: +5 progress, +10 entering acceptance (instead of +5), -1 out of
    order, and -0.1 on every step."""
    accepts, out_of_order = _events(product)
    r = np.full(product.delta.shape, -0.1)
    r += np.where(accepts, 10.0, np.where(product.progress, 5.0, np.where(out_of_order, -1.0, 0)))
    return RewardTable.ending(_expand(product, r))


def lpopl_table(product: TabularProduct, gamma: float) -> RewardTable:
    """Potential-based shaping with ``Phi(q) = -dist(q)``: ``-0.1 + gamma Phi(q') - Phi(q)``,
    +10 entering acceptance. A rejecting sink gets one below the lowest finite potential."""
    dist = product.dfa_distance
    finite = dist[np.isfinite(dist)]
    phi = -np.where(np.isfinite(dist), dist, finite.max() + 1.0)
    accepts, _ = _events(product)
    r = -0.1 + gamma * phi[product.delta] - phi[:, None] + np.where(accepts, 10.0, 0.0)
    return RewardTable.ending(_expand(product, r))


def learned_table(product: TabularProduct, table: np.ndarray, gamma: float,
                  visited: np.ndarray | None = None) -> tuple[RewardTable, float]:
    """A learned ``r[s, q, a]`` as the agent's :class:`RewardTable`, and the scale divided by.

    State-actions no training segment visited have no learned value; they get
    one the DFA justifies: the largest visited value in an accepting DFA state
    (every score ranks acceptance first), the smallest in a rejecting sink, and
    the median elsewhere (neither lure nor wall). The table is then mapped
    affinely so that its maximum is 0 and its median -1, and done product
    states are absorbing (:func:`~rlaf_learn.q_learning.absorbing_values`).
    Under absorbing acceptance neither a shift nor a positive scale changes
    any policy's ranking; the fixed anchor keeps a zero-initialised Q table
    optimistic and keeps the units the same from one re-fit to the next, so
    the dynamic method's warm-started Q stays roughly right.
    """
    r = np.asarray(table, dtype=np.float64).reshape(-1, product.n_actions).copy()
    if not np.isfinite(r).all():
        raise RlafError("the learned reward has non-finite entries (the reward model "
                        "diverged); lower the reward model's learning rate (--reward-lr)")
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


# ----------------------------------------------------------------------------- log

class EpisodeLog:
    """One row per finished training episode: ``env_steps, episode, length, success,
    true_return``. ``env_steps`` counts every env step so far, the method's own data
    collection included; success means the DFA accepted; the true return sums the
    ``known`` reward."""

    COLUMNS = ("env_steps", "episode", "length", "success", "true_return")

    def __init__(self) -> None:
        self._parts: list[EpisodeBatch] = []
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def extend(self, batch: EpisodeBatch, offset: int = 0) -> None:
        """Append ``batch``, its ``env_steps`` shifted by ``offset`` (steps spent elsewhere)."""
        if len(batch):
            self._parts.append(replace(batch, env_steps=batch.env_steps + offset))
            self._n += len(batch)

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns as arrays (``episode`` is 1, 2, ...)."""
        if self._parts:
            self._parts = [EpisodeBatch(*(np.concatenate([getattr(b, f) for b in self._parts])
                                          for f in ("env_steps", "length", "success",
                                                    "true_return")))]
            b = self._parts[0]
        else:
            b = EpisodeBatch(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool),
                             np.zeros(0))
        return {"env_steps": b.env_steps, "episode": np.arange(1, self._n + 1),
                "length": b.length, "success": b.success, "true_return": b.true_return}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> EpisodeLog:
        """The log :meth:`arrays` described."""
        log = cls()
        log.extend(EpisodeBatch(np.asarray(arrays["env_steps"], np.int64),
                                np.asarray(arrays["length"], np.int64),
                                np.asarray(arrays["success"], bool),
                                np.asarray(arrays["true_return"], np.float64)))
        return log

    def recent(self, n: int = 100) -> tuple[float, float]:
        """Success rate and mean length of the last ``n`` episodes (NaN if none)."""
        if not self._n:
            return math.nan, math.nan
        # Only the last few parts: the runner asks after every chunk, and joining the
        # whole log each time would make a long run quadratic.
        parts, rows = [], 0
        for b in reversed(self._parts):
            parts.append(b)
            rows += len(b)
            if rows >= n:
                break
        success = np.concatenate([b.success for b in reversed(parts)])[-n:]
        length = np.concatenate([b.length for b in reversed(parts)])[-n:]
        return float(success.mean()), float(length.mean())

    def write_csv(self, path: Any) -> None:
        """Write ``metrics.csv``; the format is fixed so equal runs give equal files."""
        a = self.arrays()
        with open(path, "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(self.COLUMNS)
            for row in zip(a["env_steps"].tolist(), a["episode"].tolist(), a["length"].tolist(),
                           a["success"].astype(int).tolist(), a["true_return"].tolist(),
                           strict=True):
                w.writerow((*row[:4], f"{row[4]:.4f}"))


# ----------------------------------------------------------------------------- methods

class Method:
    """Base of the methods: a fixed reward, no data of its own, no rounds.

    Subclasses set :attr:`name` and :attr:`summary`, override :meth:`start`
    and, for a changing reward, :attr:`round_steps`, :meth:`update` and
    :meth:`finished`. State that a checkpoint must keep goes through
    :meth:`state` / :meth:`load_state` (JSON, numpy arrays, torch tensors).
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    #: Replay each transition for every DFA state by default (``crm``).
    counterfactual: ClassVar[bool] = False
    #: The reward is learned from the DFA's preferences (RLAF), not given.
    learned: ClassVar[bool] = False

    def __init__(self, product: TabularProduct, config: TrainConfig) -> None:
        self.product, self.config = product, config
        #: Env steps the method spent collecting its own data.
        self.env_steps = 0
        #: Wall time spent on reward learning (rollouts, scoring, fitting).
        self.reward_seconds = 0.0
        #: Agent steps between :meth:`update` calls; ``None``: the reward never changes.
        self.round_steps: int | None = None

    def start(self, rng: np.random.Generator) -> RewardTable:
        """The reward the agent starts with (may collect data and learn)."""
        raise NotImplementedError

    def update(self, learner: QLearner, rng: np.random.Generator) -> RewardTable | None:
        """Called every :attr:`round_steps` agent steps; a new table or ``None``."""
        return None

    def finished(self, evals: list[dict[str, float]]) -> bool:
        """Whether to stop before the budget, given the greedy evaluations so far."""
        return False

    def min_budget(self) -> int:
        """Env steps the method needs before the agent can take one step."""
        return 0

    def info(self) -> dict[str, Any]:
        """What the run's summary reports about the method."""
        return {}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        """``(json, arrays, tensors)`` to restore the method from a checkpoint."""
        return {"env_steps": self.env_steps, "reward_seconds": self.reward_seconds}, {}, {}

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`state` gave."""
        self.env_steps = int(js["env_steps"])
        self.reward_seconds = float(js["reward_seconds"])


#: Every method, by its ``--method`` name.
METHODS: dict[str, type[Method]] = {}


def register_method(cls: type[Method]) -> type[Method]:
    """Class decorator: make ``cls`` available as ``--method cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    METHODS[cls.name] = cls
    return cls


def get_method(name: str) -> type[Method]:
    """The method called ``name``; an unknown one raises an error listing the known names."""
    try:
        return METHODS[name]
    except KeyError:
        close = difflib.get_close_matches(name, METHODS, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise RlafError(f"unknown method {name!r}; {hint}choose one of "
                        + ", ".join(METHODS)) from None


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
        return lpopl_table(self.product, self.config.gamma)


class _Learned(Method):
    """Shared by the RLAF methods: one reward model, its fit statistics."""

    learned = True

    def __init__(self, product: TabularProduct, config: TrainConfig) -> None:
        super().__init__(product, config)
        t0 = time.perf_counter()
        from rlaf_learn.reward_model import RewardConfig  # imports torch: part of the cost

        self.reward_seconds += time.perf_counter() - t0
        self.reward_config = RewardConfig(gamma=config.gamma, lr=config.reward_lr,
                                          epochs=config.reward_epochs, seed=config.seed)
        self.model: Any = None
        self.accuracy = math.nan
        self.scale = 1.0
        self.fits = 0

    def _fit(self, call: Callable[[], Any]) -> Any:
        """Run a reward fit; a diverged one names the CLI flag to change."""
        try:
            return call()
        except RlafError as exc:
            if "non-finite" not in str(exc):
                raise
            raise RlafError(f"{exc}. From the command line: pass a smaller --reward-lr "
                            f"(now {self.config.reward_lr})") from None

    def _table(self, fit: Any) -> RewardTable:
        self.model, self.accuracy, self.fits = fit.model, float(fit.heldout_accuracy), self.fits + 1
        table, self.scale = learned_table(self.product, fit.table, self.config.gamma,
                                          fit.visited)
        return table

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
        from rlaf_learn.reward_model import TableReward

        super().load_state(js, arrays, tensors)
        self.accuracy, self.scale, self.fits = float(js["accuracy"]), float(js["scale"]), \
            int(js["fits"])
        if tensors:
            self.model = TableReward.for_product(self.product)
            self.model.load_state_dict({k[6:]: v for k, v in tensors.items()})


@register_method
class StaticMethod(_Learned):
    """RLAF, static: the reward is learned once from coverage segments, then Q-learning."""

    name = "static"
    summary = ("RLAF: reward learned once from random coverage segments ranked by the DFA, "
               "then Q-learning on it")

    def min_budget(self) -> int:
        return (self.config.n_segments or 0) * self.config.segment_length

    def start(self, rng: np.random.Generator) -> RewardTable:
        t0 = time.perf_counter()
        from rlaf_learn.reward_model import learn_reward

        c = self.config
        n = c.n_segments or 0
        fit, _, _ = self._fit(lambda: learn_reward(
            self.product, rng, n_segments=n, length=c.segment_length,
            config=self.reward_config, coverage=True))
        self.env_steps += n * c.segment_length
        table = self._table(fit)
        self.reward_seconds += time.perf_counter() - t0
        return table


@register_method
class DynamicMethod(_Learned):
    """RLAF, dynamic: collect with the current policy, re-fit the reward, continue Q-learning.

    Each round rolls out ``round_segments`` start-state segments of
    ``round_length`` steps, epsilon-greedy on the current Q, labels new pairs
    among all segments so far, continues training the reward model on all
    pairs, and continues Q-learning for ``round_steps`` agent steps on the new
    table. It stops once ``patience`` consecutive round evaluations succeed at
    least ``stop_success`` of the time with mean lengths within 2% of each other.
    Rollouts explore around the greedy policy (``collect_epsilon``) so that
    their pairs do not all tie.
    """

    name = "dynamic"
    summary = ("RLAF: rounds of rollouts with the current policy, reward re-fitted on all "
               "preferences so far, Q-learning continued until evaluation is stable")

    def __init__(self, product: TabularProduct, config: TrainConfig) -> None:
        super().__init__(product, config)
        self.round_steps = config.round_steps
        self.segments: Any = None
        self.prefs: Any = None
        self.rounds = 0

    def min_budget(self) -> int:
        return self.config.round_segments * self.config.round_length

    def _round(self, rng: np.random.Generator, policy: np.ndarray | None,
               epsilon: float) -> RewardTable:
        t0 = time.perf_counter()
        from rlaf_learn.preferences import Preferences, preferences
        from rlaf_learn.reward_model import train_reward
        from rlaf_learn.scoring import ScoreWeights, subtask_scores
        from rlaf_learn.trajectories import concat, rollout_segments

        c = self.config
        new = rollout_segments(self.product, c.round_segments, c.round_length, rng,
                               policy=policy, coverage=False, epsilon=epsilon)
        self.env_steps += c.round_segments * c.round_length
        self.segments = new if self.segments is None else concat(self.segments, new)
        scores = subtask_scores(self.product, self.segments, ScoreWeights())
        # New pairs are drawn among all segments so far, so old and new get compared.
        fresh = preferences(scores, c.pairs_per_segment * c.round_segments, rng)
        self.prefs = fresh if self.prefs is None else Preferences(
            *(np.concatenate([getattr(self.prefs, f), getattr(fresh, f)])
              for f in ("first", "second", "label")))
        config = replace(self.reward_config, seed=c.seed * 1000 + self.rounds)
        fit = self._fit(lambda: train_reward(self.product, self.segments, self.prefs, config,
                                             model=self.model))
        self.rounds += 1
        table = self._table(fit)
        self.reward_seconds += time.perf_counter() - t0
        return table

    def start(self, rng: np.random.Generator) -> RewardTable:
        return self._round(rng, None, 1.0)

    def update(self, learner: QLearner, rng: np.random.Generator) -> RewardTable | None:
        p = self.product
        policy = learner.q.reshape(p.n_env_states, p.n_dfa_states, p.n_actions)
        eps = self.config.collect_epsilon
        return self._round(rng, policy, learner.epsilon() if eps is None else eps)

    def finished(self, evals: list[dict[str, float]]) -> bool:
        c = self.config
        last = [e for e in evals if e.get("round_end")][-c.patience:]
        if len(last) < c.patience or any(e["success_rate"] < c.stop_success for e in last):
            return False
        lengths = [e["mean_length"] for e in last]
        return max(lengths) <= 1.02 * min(lengths)

    def info(self) -> dict[str, Any]:
        return {**super().info(), "rounds": self.rounds,
                "segments": 0 if self.segments is None else self.segments.n,
                "pairs": 0 if self.prefs is None else len(self.prefs)}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        js, arrays, tensors = super().state()
        js["rounds"] = self.rounds
        if self.segments is not None:
            for f in ("states", "dfa_states", "actions", "label_ids"):
                arrays[f"segments.{f}"] = getattr(self.segments, f)
            for f in ("first", "second", "label"):
                arrays[f"prefs.{f}"] = getattr(self.prefs, f)
        return js, arrays, tensors

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        from rlaf_learn.preferences import Preferences
        from rlaf_learn.trajectories import Segments

        super().load_state(js, arrays, tensors)
        self.rounds = int(js["rounds"])
        if "segments.states" in arrays:
            self.segments = Segments(*(arrays[f"segments.{f}"] for f in
                                       ("states", "dfa_states", "actions", "label_ids")))
            self.prefs = Preferences(*(arrays[f"prefs.{f}"] for f in ("first", "second",
                                                                      "label")))
