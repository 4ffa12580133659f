"""The neural route's reward model: a potential ``phi(s, q)`` learned from the DFA's preferences.

Where no table can hold ``r(s, q, a)`` (DQN, TD3: DESIGN 5), the reward model
is an MLP over the observation features and the one-hot DFA state, in the
potential form the ``online`` method uses: the agent is paid

    ``r = -c + gamma * phi(s', q') - phi(s, q)``   (and ``-c gamma / (1 - gamma)`` more on
    entering a rejecting sink; ``phi = 0`` in done DFA states)

so that, whatever the fit, the optimal policies are those of the sparse task
(Ng et al. 1999): the reward model can slow the agent down, never teach it to
circle. Under this reward the discounted return of a segment of ``T`` steps
telescopes to ``gamma^T phi(s_T, q_T) - phi(s_0, q_0)`` (plus a constant of the
length), so a segment is held by its two ends (:class:`EndpointSegments`) and
the margin ranking loss of DESIGN 5 (or Bradley-Terry) is taken on those returns,
undiscounted (``gamma = 1`` in the fit: the score ranks ``S(end) - S(start)``,
which only the undiscounted return of a potential matches; discounted, a segment
that stays at a high progress level would be charged ``(1 - gamma^T) w_s level``
and the fit would have to flatten the levels to undo it, as it did).

The DFA's score of a segment is the subtask score made relative to where the
segment starts, ``S(s_T, q_T) - S(s_0, q_0)`` with ``S(s, q) = w_s level(q) -
w_d d(s, q)``: the progress level and the distance to the nearest next subgoal,
as in :mod:`rlaf_learn.feedback.scoring`, with ``w_s = w_d (2 cap + 1)`` so that
one more subgoal outranks any change of distance. Segments that start in the start state (a
policy's episodes) are ranked as by ``S(s_T, q_T)`` alone, the paper's score;
coverage segments start anywhere, and for them this is the progress made
*within* the segment, as ``N_s`` is for the tabular route's coverage segments
(the start's distance is subtracted too, since a potential that must rank the
two ends of every segment can only be consistent with a score of both ends).

Units: the network (:class:`PotentialNet`) is ``w_s level(q) + f(s, q)``: the DFA
gives the level, ``f`` is learned. The hinge fixes ``f``'s order, not its units,
so after each fit ``f`` is mapped to the distance to the next subgoal by an
order-preserving (isotonic) fit to ``d`` on each DFA state's training states;
``phi`` is then
minus the discounted cost of the steps to go, ``-c (1 - gamma^steps) / (1 -
gamma)`` with ``steps`` that distance plus a typical subgoal gap per further DFA
level: the form of the ``online`` value prior
(:func:`rlaf_learn.methods.online.neural_potential`), with the learned distance
in place of the env's, so that the reward's scale is that of the step cost
whatever the margin. The reward of replayed transitions under it is
:class:`rlaf_learn.feedback.potential.PotentialReward`.

Input normalisation: the flat features (:meth:`ObsParts.features
<rlaf_learn.agents.observations.ObsParts.features>`, bounded boxes already in
[-1, 1]) are standardised by the mean and spread of the first fit's training
states, kept fixed afterwards so that a re-fit continues the same function.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from rlaf_learn.agents.encoders import Encoder, mlp
from rlaf_learn.agents.observations import ObsParts
from rlaf_learn.feedback.potential import (
    Potential,
    done_states,
    levels_beyond,
    sink_states,
    steps_value,
)
from rlaf_learn.feedback.preferences import Preferences, split
from rlaf_learn.feedback.reward_config import PotentialConfig, RewardConfig, RewardDivergedError
from rlaf_learn.feedback.reward_model import (
    bt_loss,
    hinge_loss,
    preference_accuracy,
    torch_threads,
)
from rlaf_learn.feedback.scoring import level_table
from rlaf_spec import DFA

__all__ = ["EndpointSegments", "PotentialFit", "PotentialNet", "Scores", "check_finite",
           "fit_potential", "relative_scores", "steps_potential"]

@dataclass(frozen=True, eq=False)
class EndpointSegments:
    """Segments of ``length`` steps held by their ends: observation parts (``{path: (N, ...)}``),
    DFA states ``(N,)`` and the distance to the next subgoal at each end (a segment that
    reached a done DFA state stays there: acceptance and sinks are absorbing, DESIGN 5.1)."""

    start: dict[str, np.ndarray]
    start_q: np.ndarray
    start_d: np.ndarray
    end: dict[str, np.ndarray]
    end_q: np.ndarray
    end_d: np.ndarray
    length: int

    @property
    def n(self) -> int:
        return int(self.start_q.size)

    FIELDS = ("start_q", "start_d", "end_q", "end_d")

    def concat(self, other: EndpointSegments) -> EndpointSegments:
        """These segments, then ``other``'s (of the same length)."""
        if other.length != self.length:
            raise ValueError(f"segments of {other.length} steps after ones of {self.length}")
        cat = np.concatenate
        return EndpointSegments(
            {k: cat([v, other.start[k]]) for k, v in self.start.items()},
            cat([self.start_q, other.start_q]), cat([self.start_d, other.start_d]),
            {k: cat([v, other.end[k]]) for k, v in self.end.items()},
            cat([self.end_q, other.end_q]), cat([self.end_d, other.end_d]), self.length)

    def arrays(self) -> dict[str, np.ndarray]:
        """As named arrays (a checkpoint's)."""
        out = {f"start[{k}]": v for k, v in self.start.items()}
        out |= {f"end[{k}]": v for k, v in self.end.items()}
        out |= {f: getattr(self, f) for f in self.FIELDS}
        out["length"] = np.array(self.length)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> EndpointSegments:
        """Restore what :meth:`arrays` gave."""
        start = {k[6:-1]: v for k, v in arrays.items() if k.startswith("start[")}
        end = {k[4:-1]: v for k, v in arrays.items() if k.startswith("end[")}
        return cls(start, arrays["start_q"], arrays["start_d"], end, arrays["end_q"],
                   arrays["end_d"], int(arrays["length"]))


@dataclass(frozen=True, eq=False)
class Scores:
    """The DFA's scores of segments (:func:`relative_scores`)."""

    score: np.ndarray
    """``(N,)``: ``S(end) - S(start)``."""
    start: np.ndarray
    """``(N,)``: ``S`` at the starts."""
    end: np.ndarray
    """``(N,)``: ``S`` at the ends."""
    top: float
    """``S`` of acceptance."""
    w_s: float
    """The weight of a progress level."""


def relative_scores(dfa: DFA, segs: EndpointSegments, w_d: float = 1.0) -> Scores:
    """The DFA's scores, ``S(s, q) = w_s level(q) - w_d min(d, cap)`` with ``cap`` the largest
    finite distance of these segments plus one (a sink's distance is ``cap``) and
    ``w_s = w_d (2 cap + 1)``; a segment's score is ``S(end) - S(start)`` (module doc), so
    one more subgoal outranks any change of distance between the two ends."""
    levels = level_table(dfa)
    sinks = sink_states(dfa)
    d = np.concatenate([segs.start_d, segs.end_d])
    finite = d[np.isfinite(d)]
    cap = float(finite.max()) + 1.0 if finite.size else 1.0
    w_s = w_d * (2.0 * cap + 1.0)

    def s(q: np.ndarray, dist: np.ndarray) -> np.ndarray:
        return w_s * levels[q] - w_d * np.where(sinks[q], cap, np.minimum(dist, cap))

    s0, s1 = s(segs.start_q, segs.start_d), s(segs.end_q, segs.end_d)
    top = w_s * float(levels[list(dfa.accepting)].max()) if dfa.accepting else float(
        max(s0.max(), s1.max()))
    return Scores(s1 - s0, s0, s1, top, w_s)


class PotentialNet(nn.Module):
    """``phi(s, q) = w_s level(q) + f(s, q)``, in the units of the score ``S``: the DFA gives
    the progress level (its weight ``w_s`` is the score's, set by each fit), and ``f``, an
    :class:`~rlaf_learn.agents.encoders.Encoder` (CNNs for image parts) then an MLP over
    standardised flat features, learns from the preferences what the DFA cannot know: how
    the env state stands to the next subgoal. The hinge margin is then one step of the
    distance; the offset to ``S`` is set after each fit (:attr:`PotentialFit.offset`)."""

    mean: torch.Tensor
    std: torch.Tensor
    normalised: torch.Tensor
    levels: torch.Tensor
    w_s: torch.Tensor

    def __init__(self, parts: ObsParts, dfa: DFA, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.parts, self.n_q = parts, dfa.states
        self.encoder = Encoder(parts, dfa.states)
        self.head = mlp([self.encoder.out_dim, *hidden, 1])
        width = parts.flat_width(dfa.states)
        self.register_buffer("mean", torch.zeros(width))
        self.register_buffer("std", torch.ones(width))
        self.register_buffer("normalised", torch.zeros(()))
        self.register_buffer("levels", torch.from_numpy(level_table(dfa)).float())
        self.register_buffer("w_s", torch.zeros(()))

    def inputs(self, obs: dict[str, np.ndarray], q: np.ndarray
               ) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
        """A batch of observation parts and DFA states as the network's inputs."""
        q = np.asarray(q, np.int64)
        x = torch.from_numpy(self.parts.features(obs, q, self.n_q))
        return x, {p.path: torch.from_numpy(np.ascontiguousarray(obs[p.path]))
                   for p in self.parts.images}, torch.from_numpy(q)

    def normalise(self, x: torch.Tensor) -> None:
        """Fix the standardisation from the features ``x`` (once)."""
        if float(self.normalised):
            return
        self.mean.copy_(x.mean(dim=0))
        std = x.std(dim=0) if x.shape[0] > 1 else torch.ones_like(self.std)
        self.std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))
        self.normalised.fill_(1.0)

    def learned(self, x: torch.Tensor, images: dict[str, torch.Tensor]) -> torch.Tensor:
        """The learned part ``f``."""
        return self.head(self.encoder((x - self.mean) / self.std, images)).squeeze(-1)

    def forward(self, x: torch.Tensor, images: dict[str, torch.Tensor], q: torch.Tensor
                ) -> torch.Tensor:
        return self.w_s * self.levels[q] + self.learned(x, images)

    def values(self, obs: dict[str, np.ndarray], q: np.ndarray, chunk: int = 65_536
               ) -> np.ndarray:
        """The learned part ``f`` of a batch as float64 numpy, without gradients."""
        out = np.empty(np.asarray(q).size)
        with torch.no_grad():
            for a in range(0, out.size, chunk):
                sl = slice(a, a + chunk)
                x, img, _ = self.inputs({k: v[sl] for k, v in obs.items()}, np.asarray(q)[sl])
                out[sl] = self.learned(x, img).double().numpy()
        return out


@dataclass(frozen=True)
class PotentialFit:
    """What a fit of :func:`fit_potential` reports, and the map to steps to go it sets."""

    heldout_accuracy: float
    """Held-out strict pairs whose preferred segment has the higher return (NaN: none)."""
    train_loss: float
    seconds: float
    scale: float
    offset: tuple[float, ...]
    """Where a DFA state has no calibration knots, the learned distance to the next subgoal
    is ``-(scale f + offset[q])``: the least-squares slope of ``-w_d min(d, cap)`` on ``f``
    over the live training states (``> 0``) and the mean remainder in ``q``."""
    knots: tuple[tuple[tuple[float, ...], tuple[float, ...]] | None, ...]
    """Per DFA state, ``(f values, -d values)`` of the isotonic (order-preserving) fit of
    ``-w_d min(d, cap)`` on ``f`` over its live training states: the hinge fixes ``f``'s
    order, not its units, and the map from one to the other need not be a line (a line
    left the learned distance 5 steps below 0 at DungeonQuestContinuous' key, a plateau
    with no slope to it). ``None``: the line above."""
    gap: float
    """Env steps a further progress level is taken to cost (:func:`steps_potential`)."""


def fit_potential(net: PotentialNet, segs: EndpointSegments, prefs: Preferences,
                  dfa: DFA, reward: RewardConfig, config: PotentialConfig, *,
                  gamma: float, seed: int, gap: float, w_d: float = 1.0,
                  batches: int | None = None) -> PotentialFit:
    """Train ``net`` so that each preferred segment's return ``phi(end) - phi(start)`` beats
    the other's (``reward.loss``: margin ranking or Bradley-Terry), with Adam on
    mini-batches of pairs; ``reward.holdout`` of the pairs are held out. ``seed`` seeds the
    split and the batch order (nothing global); torch runs on ``reward.threads`` threads.
    ``batches`` is the number of Adam steps (passes over the pairs in a fresh order each,
    the last cut short); None: ``config.epochs`` whole passes.
    Raises :class:`RewardDivergedError` if the loss becomes non-finite."""
    t0 = time.perf_counter()
    sc = relative_scores(dfa, segs, w_d)
    net.w_s.fill_(sc.w_s)
    train, held = split(prefs, reward.holdout, np.random.default_rng(seed))
    if reward.loss == "hinge":
        train = train[train.strict]
    # The segments' starts, then their ends (row i + segs.n is the end of segment i).
    both = {k: np.concatenate([v, segs.end[k]]) for k, v in segs.start.items()}
    q = np.concatenate([segs.start_q, segs.end_q])
    x, img, q_in = net.inputs(both, q)
    net.normalise(x)
    # Undiscounted: the score ranks S(end) - S(start), which a potential's return matches
    # only so; discounted, ``gamma^T phi(end) - phi(start)`` would charge a segment that
    # stays at a high level ``(1 - gamma^T) w_s level`` and the fit would flatten the levels.
    disc = 1.0
    first, second = torch.from_numpy(train.first), torch.from_numpy(train.second)
    label = torch.from_numpy(train.label).float()
    gen = torch.Generator().manual_seed(seed)

    def returns(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The returns of segments ``a`` and of segments ``b``, in one call of the net."""
        idx = torch.cat([a, b, a + segs.n, b + segs.n])
        v = net(x[idx], {k: t[idx] for k, t in img.items()}, q_in[idx])
        r = disc * v[2 * a.numel():] - v[:2 * a.numel()]
        return r[:a.numel()], r[a.numel():]

    def loss_of(r1: torch.Tensor, r2: torch.Tensor, lab: torch.Tensor) -> torch.Tensor:
        if reward.loss == "hinge":
            return hinge_loss(r1, r2, lab, reward.margin)
        return bt_loss(r1, r2, lab)

    n = len(train)
    per_pass = -(-n // config.batch_size)
    left = (config.epochs * per_pass if batches is None else batches) if n else 0
    total, seen = torch.zeros(()), 0
    with torch_threads(reward.threads):
        opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=reward.weight_decay)
        epoch = 0
        while left > 0:  # passes over the pairs in a fresh order; the last may stop short
            order = torch.randperm(n, generator=gen)
            total, seen = torch.zeros(()), 0
            for b in range(0, min(n, left * config.batch_size), config.batch_size):
                pick = order[b:b + config.batch_size]
                loss = loss_of(*returns(first[pick], second[pick]), label[pick])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += loss.detach() * pick.numel()
                seen += pick.numel()
            left -= per_pass
            epoch += 1
            if not torch.isfinite(total):
                raise RewardDivergedError(
                    f"the potential model's {reward.loss} loss became non-finite in epoch "
                    f"{epoch} (lr={config.lr}); lower --potential-lr")
        f = net.values(both, q)
    # f is in S's units by construction (the level term; the margin, one step): its offset
    # to S's distance term is the mean difference on the live training states.
    levels = net.levels.double().numpy()[q]
    target = np.concatenate([sc.start, sc.end]) - sc.w_s * levels
    live = ~done_states(dfa)[q]
    scale, common = _line(f[live], target[live])
    rest = target - scale * f
    offset = tuple(float(np.mean(rest[live & (q == k)])) if (live & (q == k)).any()
                   else common for k in range(dfa.states))
    knots = tuple(_isotonic(f[live & (q == k)], target[live & (q == k)])
                  if (live & (q == k)).sum() >= 2 else None for k in range(dfa.states))
    phi = sc.w_s * levels + f
    acc = preference_accuracy(disc * phi[segs.n:] - phi[:segs.n], held)
    return PotentialFit(acc, float(total) / max(seen, 1), time.perf_counter() - t0, scale,
                        offset, knots, float(gap))


def _isotonic(x: np.ndarray, y: np.ndarray
              ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The nondecreasing least-squares fit of ``y`` on ``x`` (pool adjacent violators), as
    knots ``(x, y)``: each pooled block at its mean ``x``, for :func:`numpy.interp`."""
    order = np.argsort(x, kind="stable")
    xs: list[float] = []
    ys: list[float] = []
    ws: list[float] = []
    for xi, yi in zip(x[order].tolist(), y[order].tolist(), strict=True):
        xs.append(xi)
        ys.append(yi)
        ws.append(1.0)
        while len(ys) > 1 and ys[-2] > ys[-1]:
            w = ws[-2] + ws[-1]
            ys[-2:] = [(ys[-2] * ws[-2] + ys[-1] * ws[-1]) / w]
            xs[-2:] = [(xs[-2] * ws[-2] + xs[-1] * ws[-1]) / w]
            ws[-2:] = [w]
    return tuple(xs), tuple(ys)


def _line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """``(a, b)`` of the least-squares ``y ~ a x + b`` with ``a > 0`` (``a = 1`` where the
    fit gives none: too few points, no spread, or the wrong sign)."""
    if x.size < 2 or np.var(x) < 1e-12:
        return 1.0, float(np.mean(y - x)) if x.size else 0.0
    a = float(np.cov(x, y)[0, 1] / np.var(x, ddof=1))
    if not a > 0:
        a = 1.0
    return a, float(np.mean(y) - a * np.mean(x))


def steps_potential(net: PotentialNet, fit: PotentialFit, dfa: DFA, step_cost: float,
                    gamma: float) -> Potential:
    """``phi(s, q) = -c (1 - gamma^steps) / (1 - gamma)`` with ``steps`` the learned distance
    to the next subgoal (``f`` mapped through the calibration, :attr:`PotentialFit.knots`;
    at least 0), plus ``gap`` for every progress level beyond that subgoal still to go (the
    ``online`` value prior's form, :mod:`rlaf_learn.feedback.potential`, with the learned
    distance in place of the env's)."""
    offset = np.asarray(fit.offset, dtype=np.float64)
    knots = [None if k is None else (np.asarray(k[0]), np.asarray(k[1])) for k in fit.knots]
    beyond = levels_beyond(dfa)

    def phi(obs: dict[str, np.ndarray], q: np.ndarray, stored: np.ndarray | None = None
            ) -> np.ndarray:
        f = net.values(obs, q)
        learned = -(fit.scale * f + offset[q])
        for k in np.unique(q).tolist():
            kn = knots[k]
            if kn is not None:
                at = q == k
                learned[at] = -np.interp(f[at], kn[0], kn[1])
        steps = fit.gap * beyond[q] + np.maximum(learned, 0.0)
        return steps_value(steps, step_cost, gamma)

    return phi


def check_finite(fit: PotentialFit) -> None:
    """A fit whose map to steps is not finite has diverged."""
    values = [fit.scale, fit.gap, *fit.offset]
    values += [v for k in fit.knots if k is not None for v in (*k[0], *k[1])]
    if not all(math.isfinite(v) for v in values):
        raise RewardDivergedError("the potential model's values are not finite (it diverged); "
                                  "lower --potential-lr")
