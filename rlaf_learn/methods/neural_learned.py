"""``static`` and ``dynamic`` on the neural route: the learned potential for DQN and TD3.

The tabular route's RLAF methods (:mod:`rlaf_learn.methods.rlaf`) learn a
table ``r[s, q, a]``; here, where no table can hold the product, they learn the
MLP potential of :mod:`rlaf_learn.feedback.potential_model` from the same
kind of preferences, and the agent's replay buffer is relabelled with the new
reward after every fit (its counterfactual copies use it too).

- ``static``: ``n_segments`` coverage segments (on a shipped env a random point
  and a random live DFA state; a user's env starts as its reset starts it; then
  ``segment_length`` uniformly random actions, acceptance and sinks absorbing),
  ranked, one fit, then the agent, whose replay buffer starts with the segments'
  moves (``replay_segments``). Their env steps count on the fair clock (DESIGN 5.2).
- ``dynamic``: the first round is the untrained policy's, a uniformly random one,
  taken as static's segments are: ``first_round / round_length`` coverage segments of
  ``round_length`` steps (10,000 env steps by default, against static's 15,000), ranked,
  fitted, and replayed by the agent. After it the agent's own episodes are cut into
  windows of ``round_length`` steps (a window cut short by acceptance or a sink stays
  there, absorbing; one cut short by the step limit is dropped); every
  ``round_steps`` agent steps ``round_segments`` windows drawn uniformly from the
  round's are added, ``round_pairs`` new pairs per window are drawn among all windows
  so far, and the potential is trained further (``PotentialConfig.refit``). It stops
  as the tabular ``dynamic`` does, on ``patience`` stable round evaluations.

What a learner keeps (the network, the segments, the pairs, the windows not yet
used) is in its checkpoint, so a resumed run continues the uninterrupted one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from rlaf_learn.agents.observations import obs_parts
from rlaf_learn.agents.q_learning import EpisodeBatch
from rlaf_learn.agents.replay import ReplayBuffer, RewardFn, encode_letter
from rlaf_learn.feedback.potential import PotentialReward, done_states
from rlaf_learn.feedback.potential_model import (
    EndpointSegments,
    PotentialFit,
    PotentialNet,
    check_finite,
    fit_potential,
    relative_scores,
    steps_potential,
)
from rlaf_learn.feedback.preferences import Preferences, preferences
from rlaf_learn.feedback.reward_config import RewardDivergedError
from rlaf_learn.feedback.scoring import SubgoalDistance
from rlaf_learn.methods.rlaf import DynamicSettings, LearnedSettings, StaticSettings, stable
from rlaf_learn.tasks.task import DISTANCES_INFO
from rlaf_spec.errors import RlafError

__all__ = ["NeuralDynamic", "NeuralLearner", "NeuralStatic", "STEP_COST"]

#: The step cost ``c`` of the potential form's base reward (the value prior's units).
STEP_COST = 1.0


def random_action(space: spaces.Space[Any], rng: np.random.Generator) -> Any:
    """A uniformly random action of a ``Discrete`` or bounded ``Box`` space, from ``rng``."""
    if isinstance(space, spaces.Discrete):
        return int(space.start) + int(rng.integers(int(space.n)))
    if isinstance(space, spaces.Box):
        return rng.uniform(space.low, space.high).astype(space.dtype)
    raise RlafError(f"no random action for the action space {space}")


class NeuralLearner:
    """A learned reward on the neural route, which
    :class:`~rlaf_learn.experiments.neural.NeuralRun` drives: the potential network, its
    segments and pairs, its fits.

    ``product`` is the run's product env (``observation="dict"``); ``make_product``
    makes another copy (the coverage segments' rollouts); ``coverage_options(q)`` are the
    reset options of a coverage start in DFA state ``q`` (``None``: the env's own start).
    """

    settings: LearnedSettings

    def __init__(self, product: Any, settings: Any, *, gamma: float, seed: int,
                 make_product: Callable[[], Any],
                 coverage_options: Callable[[int], dict[str, Any] | None]) -> None:
        self.settings, self.gamma, self.seed = settings, gamma, seed
        self.dfa = product.dfa
        self.make_product, self.coverage_options = make_product, coverage_options
        self.action_space = product.action_space
        self.unwrapped = product.unwrapped
        self.parts = obs_parts(product.observation_space["env"], warn=False)
        self.distance = SubgoalDistance(self.dfa, product.unwrapped, settings.distance or "graph")
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed * 1_000_003 + 17)
            self.net = PotentialNet(self.parts, self.dfa, settings.potential.hidden)
        self.segments: EndpointSegments | None = None
        self.prefs: Preferences | None = None
        self.fit: PotentialFit | None = None
        self.fits = 0
        #: Env steps of the learner's own data (the coverage segments).
        self.env_steps = 0
        self.reward_seconds = 0.0
        #: The segments' transitions, as ReplayBuffer.add's arguments, until :meth:`fill`.
        self._moves: list[tuple[Any, ...]] = []

    # ---- what the run calls
    def min_budget(self) -> int:
        """Env steps of the reward data :meth:`start` collects at most (coverage segments
        may end early), before the agent's first step."""
        return 0

    def start(self, rng: np.random.Generator) -> RewardFn:
        """The reward the agent starts with (may collect data and fit)."""
        raise NotImplementedError

    def round_end(self, agent_steps: int) -> int | None:
        """The agent steps after ``agent_steps`` at which :meth:`update` is next called."""
        return None

    def observe(self, buffer: ReplayBuffer, batch: EpisodeBatch) -> None:
        """The episodes of the last chunk, whose transitions are the newest in ``buffer``."""

    def fill(self, buffer: ReplayBuffer) -> None:
        """Put the learner's own transitions (the coverage segments' moves kept by
        :meth:`_rollouts`) into the agent's new ``buffer``, once, after :meth:`start`: each
        as the agent's run stores its own (with the distances where the buffer keeps them),
        rewarded by the buffer's reward, the fitted potential."""
        keep = buffer.dist is not None
        for parts, q, a, parts2, q2, letter, env_term, dist, dist2 in self._moves:
            buffer.add(parts, q, a, parts2, q2, letter, env_term,
                       dist if keep else None, dist2 if keep else None)
        self._moves = []

    def update(self, rng: np.random.Generator) -> RewardFn | None:
        """The end of a round: a new reward, or ``None``."""
        return None

    def finished(self, evals: list[dict[str, float]]) -> bool:
        return False

    def reward(self) -> RewardFn:
        """The current reward: the step cost alone before the first fit."""
        if self.fit is None:
            return PotentialReward(self.dfa, lambda obs, q, stored: np.zeros(q.size),
                                   STEP_COST, self.gamma)
        return PotentialReward(self.dfa, steps_potential(self.net, self.fit, self.dfa,
                                                         STEP_COST, self.gamma),
                               STEP_COST, self.gamma)

    # ---- fitting
    def _refit(self, new: EndpointSegments, n_pairs: int, rng: np.random.Generator
               ) -> RewardFn:
        t0 = time.perf_counter()
        segs = new if self.segments is None else self.segments.concat(new)
        scores = relative_scores(self.dfa, segs).score
        fresh = preferences(scores, n_pairs, rng)  # among all segments: old and new compared
        prefs = fresh if self.prefs is None else Preferences(
            *(np.concatenate([getattr(self.prefs, f), getattr(fresh, f)])
              for f in ("first", "second", "label")))
        self.segments, self.prefs = segs, prefs
        s = self.settings
        # A later fit continues from the last one's network; with refit="new" it makes the
        # steps a fit of the new pairs alone would, so a round costs the same as the first.
        batches = None if self.fit is None or s.potential.refit == "all" else \
            s.potential.epochs * -(-len(fresh) // s.potential.batch_size)
        try:
            fit = fit_potential(self.net, segs, prefs, self.dfa, s.reward, s.potential,
                                gamma=self.gamma, seed=self.seed * 1000 + self.fits,
                                gap=self._gap(segs), batches=batches)
            check_finite(fit)
        except RewardDivergedError as exc:
            raise RlafError(str(exc)) from None
        self.fit = fit
        self.fits += 1
        self.reward_seconds += time.perf_counter() - t0
        return self.reward()

    def _gap(self, segs: EndpointSegments) -> float:
        """Env steps a further progress level is taken to cost: the env's typical distance
        between subgoals where it gives one (``subgoal_gap``, its mean as ``online`` takes
        it or its longest, ``PotentialConfig.gap``), else the mean or the longest finite
        distance to the next subgoal in the segments (at least 1)."""
        kind, statistic = self.settings.distance or "graph", self.settings.potential.gap
        env = self.unwrapped
        if kind != "none" and hasattr(env, "subgoal_gap"):
            return float(env.subgoal_gap(kind, statistic))
        d = np.concatenate([segs.start_d, segs.end_d])
        d = d[np.isfinite(d) & (d > 0)]
        if not d.size:
            return 1.0
        return max(1.0, float(d.max() if statistic == "max" else d.mean()))

    def _rollouts(self, n: int, length: int, rng: np.random.Generator, keep: bool
                  ) -> EndpointSegments:
        """``n`` coverage segments of ``length`` uniformly random actions in a copy of the
        product, counted in :attr:`env_steps` and timed in :attr:`reward_seconds` (their
        moves kept for :meth:`fill` if ``keep``)."""
        t0 = time.perf_counter()
        env = self.make_product()
        live = np.flatnonzero(~done_states(self.dfa))
        starts, ends, q0, q1 = [], [], np.zeros(n, np.int64), np.zeros(n, np.int64)
        d0, d1 = [], []  # the user's distances, where the task has a distance function
        try:
            for i in range(n):
                q = int(live[rng.integers(live.size)])
                obs, info = env.reset(seed=int(rng.integers(2**31)),
                                      options=self.coverage_options(q))
                starts.append(self.parts.split(obs["env"]))
                q0[i] = int(obs["dfa"])
                d0.append(info.get(DISTANCES_INFO))
                ended = bool(info["accepted"] or info["rejected"])
                for _ in range(length):
                    if ended:
                        break
                    a = random_action(self.action_space, rng)
                    obs2, _, terminated, truncated, info2 = env.step(a)
                    self.env_steps += 1
                    ended = terminated or truncated
                    if keep:
                        env_term = terminated and not (info2["accepted"] or info2["rejected"])
                        self._moves.append((
                            self.parts.split(obs["env"]), int(obs["dfa"]), a,
                            self.parts.split(obs2["env"]), int(obs2["dfa"]),
                            encode_letter(self.dfa, info2["labels"]), env_term,
                            info.get(DISTANCES_INFO), info2.get(DISTANCES_INFO)))
                    obs, info = obs2, info2
                ends.append(self.parts.split(obs["env"]))
                q1[i] = int(obs["dfa"])
                d1.append(info.get(DISTANCES_INFO))
        finally:
            env.close()
        start = {k: np.stack([o[k] for o in starts]) for k in starts[0]}
        end = {k: np.stack([o[k] for o in ends]) for k in ends[0]}
        s0 = np.stack(d0) if n and d0[0] is not None else None
        s1 = np.stack(d1) if n and d1[0] is not None else None
        segs = EndpointSegments(start, q0, self.distance(start, q0, s0), end, q1,
                                self.distance(end, q1, s1), length)
        self.reward_seconds += time.perf_counter() - t0
        return segs

    # ---- reporting and checkpoints
    def info(self) -> dict[str, Any]:
        acc = self.fit.heldout_accuracy if self.fit else math.nan
        return {"heldout_accuracy": acc, "reward_fits": self.fits,
                "segments": 0 if self.segments is None else self.segments.n,
                "pairs": 0 if self.prefs is None else len(self.prefs)}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        js: dict[str, Any] = {"env_steps": self.env_steps, "reward_seconds": self.reward_seconds,
                              "fits": self.fits,
                              "fit": None if self.fit is None else vars(self.fit)}
        arrays: dict[str, np.ndarray] = {}
        if self.segments is not None and self.prefs is not None:
            arrays |= {f"segments.{k}": v for k, v in self.segments.arrays().items()}
            arrays |= {f"prefs.{f}": getattr(self.prefs, f) for f in ("first", "second", "label")}
        tensors = {f"net.{k}": v.detach().clone() for k, v in self.net.state_dict().items()}
        return js, arrays, tensors

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        self.env_steps, self.fits = int(js["env_steps"]), int(js["fits"])
        self.reward_seconds = float(js["reward_seconds"])
        fit = js["fit"]
        self.fit = None if fit is None else PotentialFit(**{
            **fit, "offset": tuple(fit["offset"]),
            "knots": tuple(None if k is None else (tuple(k[0]), tuple(k[1]))
                           for k in fit["knots"])})
        seg = {k[9:]: v for k, v in arrays.items() if k.startswith("segments.")}
        if seg:
            self.segments = EndpointSegments.from_arrays(seg)
            self.prefs = Preferences(*(arrays[f"prefs.{f}"] for f in ("first", "second",
                                                                      "label")))
        self.net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})


class NeuralStatic(NeuralLearner):
    """``static`` on the neural route (module doc)."""

    settings: StaticSettings

    def min_budget(self) -> int:
        return self.settings.data_steps

    def start(self, rng: np.random.Generator) -> RewardFn:
        s = self.settings
        segs = self._rollouts(s.n_segments or 0, s.length, rng, s.replay_segments)
        return self._refit(segs, s.pairs_per_segment * segs.n, rng)

class NeuralDynamic(NeuralLearner):
    """``dynamic`` on the neural route (module doc)."""

    settings: DynamicSettings

    def __init__(self, product: Any, settings: Any, **kwargs: Any) -> None:
        super().__init__(product, settings, **kwargs)
        if self.settings.collect != "own":
            raise RlafError("--collect rollouts is the tabular route's; on the neural route "
                            "dynamic learns from the agent's own episodes (--collect own)")
        self._pending: list[EndpointSegments] = []
        self.rounds = 0

    def min_budget(self) -> int:
        s = self.settings
        return s.first // s.length * s.length

    def start(self, rng: np.random.Generator) -> RewardFn:
        # The first round: the untrained policy is the uniform one, and its data is taken
        # as static's is, one coverage start a segment. As the agent's own random warm-up
        # (episodes of up to 500 steps, so about 20 starts in 10,000 steps) its windows
        # covered a few corners of the env (the measurements at rlaf.py's ROUTE_DEFAULTS).
        s = self.settings
        n = s.first // s.length
        if n == 0:
            return self.reward()
        segs = self._rollouts(n, s.length, rng, keep=True)
        self.rounds += 1
        return self._refit(segs, s.pairs * n, rng)

    def round_end(self, agent_steps: int) -> int | None:
        r = self.settings.every
        return (agent_steps // r + 1) * r

    def observe(self, buffer: ReplayBuffer, batch: EpisodeBatch) -> None:
        t = self.settings.length
        total = int(batch.length.sum())
        if total == 0:
            return
        if total > buffer.capacity:
            raise RlafError(f"a chunk of {total} env steps does not fit the replay buffer "
                            f"({buffer.capacity}): raise --buffer-size")
        first = (buffer.pos - total) % buffer.capacity
        a_idx, b_idx = [], []
        offset = 0
        for length in batch.length.tolist():
            for k in range(0, length, t):
                last = min(k + t, length) - 1
                a_idx.append(offset + k)
                b_idx.append(offset + last)
            offset += length
        if not a_idx:
            return
        a = (first + np.array(a_idx)) % buffer.capacity
        b = (first + np.array(b_idx)) % buffer.capacity
        full = (np.array(b_idx) - np.array(a_idx)) == t - 1
        # The moves alone: reading their rewards would compute the newest ones now, in a
        # call whose rows depend on where the chunk ended (an evaluation point), and a
        # network's output for a row can differ in the last bits with the rows beside it,
        # so how often the run is evaluated would change what the agent learns.
        ta, tb = buffer.stored(a, rewards=False), buffer.stored(b, rewards=False)
        keep = full | buffer.automaton.done[tb.next_q]  # cut short by acceptance or a sink
        if not keep.any():
            return
        start = {k: v[keep] for k, v in ta.obs.items()}
        end = {k: v[keep] for k, v in tb.next_obs.items()}
        q0, q1 = ta.q[keep], tb.next_q[keep]
        s0 = ta.dist[keep] if ta.dist is not None else None
        s1 = tb.next_dist[keep] if tb.next_dist is not None else None
        self._pending.append(EndpointSegments(start, q0, self.distance(start, q0, s0), end,
                                              q1, self.distance(end, q1, s1), t))

    def update(self, rng: np.random.Generator) -> RewardFn | None:
        if not self._pending:
            return None
        new = self._pending[0]
        for more in self._pending[1:]:
            new = new.concat(more)
        self._pending = []
        # A uniform sample of the round's windows: on the neural route training episodes
        # start anywhere (coverage starts), and the newest windows alone would cover the
        # last few episodes' corner of the env.
        k = min(self.settings.segments, new.n)
        keep = np.sort(rng.choice(new.n, k, replace=False))
        new = EndpointSegments({k: v[keep] for k, v in new.start.items()}, new.start_q[keep],
                               new.start_d[keep], {k: v[keep] for k, v in new.end.items()},
                               new.end_q[keep], new.end_d[keep], new.length)
        self.rounds += 1
        return self._refit(new, self.settings.pairs * new.n, rng)

    def finished(self, evals: list[dict[str, float]]) -> bool:
        s = self.settings
        return stable(evals, s.patience, s.stop_success)

    def info(self) -> dict[str, Any]:
        return {**super().info(), "rounds": self.rounds}

    def state(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, torch.Tensor]]:
        js, arrays, tensors = super().state()
        js["rounds"] = self.rounds
        js["pending"] = len(self._pending)
        for i, p in enumerate(self._pending):
            arrays |= {f"pending{i}.{k}": v for k, v in p.arrays().items()}
        return js, arrays, tensors

    def load_state(self, js: dict[str, Any], arrays: dict[str, np.ndarray],
                   tensors: dict[str, torch.Tensor]) -> None:
        super().load_state(js, arrays, tensors)
        self.rounds = int(js["rounds"])
        self._pending = []
        for i in range(int(js["pending"])):
            pre = f"pending{i}."
            self._pending.append(EndpointSegments.from_arrays(
                {k[len(pre):]: v for k, v in arrays.items() if k.startswith(pre)}))
