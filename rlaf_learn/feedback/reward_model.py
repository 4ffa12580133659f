"""The learned reward ``r(s, q, a)`` of a discrete product MDP, fitted to preferences.

Last stage of the RLAF reward pipeline (DESIGN 5): segments
(:mod:`rlaf_learn.feedback.trajectories`) are scored by the DFA
(:mod:`rlaf_learn.feedback.scoring`) and paired (:mod:`rlaf_learn.feedback.preferences`); here a
reward table is trained so that the discounted return
``R = sum_t gamma^t r(s_t, q_t, a_t)`` of the preferred segment of each pair
beats the other's, and exported as a numpy table for the tabular agent.

- Model: :class:`TableReward`, one parameter per flat product state-action
  ``(s * Q + q) * A + a``, starting at 0. A state-action no segment visits
  keeps 0, which is also where the optional L2 penalty pulls rarely seen ones;
  :attr:`RewardFit.visited` says which were visited, for the agent to fill
  the others as it sees fit. With 3000 coverage segments of 30 steps (DESIGN
  5.1) every live product state-action of the small grids is visited (a
  median of 100-170 times), and 96-99.9% of those of the Student grids and
  the mountain car.
- Training: mini-batched Adam with a seeded ``torch.Generator`` for the batch
  order; nothing is seeded globally.
- Export: :func:`export_table` gives the numpy table ``r[s, q, a]``; by
  default every action in an accepting state gets the largest learned reward
  and every action in a rejecting sink the smallest
  (:attr:`RewardConfig.absorbing`).
- Loss: the pairwise margin ranking (hinge) loss ``max(0, m - (R_pref -
  R_other))`` over strict pairs (ties are skipped), or Bradley-Terry
  (cross-entropy of ``sigmoid(R_first - R_second)`` against the label, 0.5 for
  ties).
- Speed (DESIGN 5.1, trap 3): the segments become an ``(N, T)`` index matrix
  once; a mini-batch of pairs gathers its rows and the table entries in one
  tensor operation, never a Python loop over pairs.

Adding a constant to every reward adds the same amount to every return (all
segments have the same length), so only differences are learned; the agent
sees the same absorbing-acceptance semantics the segments had.

>>> import numpy as np, rlaf_learn
>>> from rlaf_learn.tasks.product import TabularProduct
>>> p = TabularProduct.from_env("rlaf/IronSword-v0")
>>> fit, seg, prefs = learn_reward(p, np.random.default_rng(0), n_segments=500, length=30)
>>> fit.table.shape, fit.table.dtype
((25, 7, 4), dtype('float32'))
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import get_args

import numpy as np
import torch
import torch.nn.functional as F

from rlaf_learn.feedback.preferences import TIE, Preferences, preferences, split
from rlaf_learn.feedback.reward_config import Absorbing, RewardConfig, RewardDivergedError
from rlaf_learn.feedback.scoring import ScoreWeights, combined_scores, subtask_scores
from rlaf_learn.feedback.trajectories import Segments, rollout_segments
from rlaf_learn.tasks.product import TabularProduct

__all__ = [
    "RewardConfig", "RewardFit", "TableReward", "bt_loss", "export_table", "hinge_loss",
    "learn_reward", "preference_accuracy", "segment_returns", "torch_threads", "train_reward",
]

log = logging.getLogger(__name__)

class TableReward(torch.nn.Module):
    """``r(s, q, a)`` as a table over the flat product state-action index, starting at 0.

    ``model(idx)`` gathers ``table[idx]`` for an index tensor of any shape, the
    index being ``(s * Q + q) * A + a`` (:meth:`Segments.flat_sa`).
    """

    def __init__(self, n_env_states: int, n_dfa_states: int, n_actions: int) -> None:
        super().__init__()
        self.shape = (n_env_states, n_dfa_states, n_actions)
        self.table = torch.nn.Parameter(torch.zeros(n_env_states * n_dfa_states * n_actions))

    @classmethod
    def for_product(cls, product: TabularProduct) -> TableReward:
        """A zero table sized for ``product``."""
        return cls(product.n_env_states, product.n_dfa_states, product.n_actions)

    def forward(self, idx: torch.Tensor) -> torch.Tensor:
        return self.table[idx]

    def numpy_table(self) -> np.ndarray:
        """The table as a float32 numpy array ``r[s, q, a]`` (a copy)."""
        return self.table.detach().cpu().numpy().astype(np.float32).reshape(self.shape)


@dataclass(frozen=True, eq=False)
class RewardFit:
    """A trained reward: the table for the agent, the model to train further, diagnostics."""

    table: np.ndarray
    """``(n_env_states, n_dfa_states, n_actions)`` float32: ``r[s, q, a]`` for the agent."""
    model: TableReward
    """The torch module; pass it back as ``train_reward(..., model=fit.model)`` to go on."""
    train_loss: float
    """Loss over the training pairs after training (for the hinge, over the strict ones)."""
    heldout_accuracy: float
    """Fraction of held-out strict pairs whose preferred segment has the higher return
    (a return tie counts as wrong); NaN when no strict pair is held out."""
    seconds: float
    """Wall time of the training."""
    visited: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """``(S, Q, A)`` bool: the state-actions the training segments visit."""


def hinge_loss(r_first: torch.Tensor, r_second: torch.Tensor, label: torch.Tensor,
               margin: float = 1.0) -> torch.Tensor:
    """Mean over strict pairs of ``max(0, m - (R_preferred - R_other))``; ties excluded.

    0 when there is no strict pair. It is 0 exactly when every strict pair's
    preferred return exceeds the other's by at least ``margin``.
    """
    # sign is +1 (first preferred), -1 (second preferred) or 0 (tie, weight 0).
    sign = 2.0 * label - 1.0
    strict = (label != TIE).to(r_first.dtype)
    per_pair = torch.relu(margin - sign * (r_first - r_second)) * strict
    return per_pair.sum() / strict.sum().clamp(min=1.0)


def bt_loss(r_first: torch.Tensor, r_second: torch.Tensor, label: torch.Tensor
            ) -> torch.Tensor:
    """Bradley-Terry: cross-entropy of ``P(first > second) = sigmoid(R_first - R_second)``
    against the label (1, 0, or 0.5 for a tie), mean over pairs."""
    return F.binary_cross_entropy_with_logits(r_first - r_second, label.to(r_first.dtype))


def export_table(model: TableReward, product: TabularProduct, absorbing: str = "bounds",
                 visited: np.ndarray | None = None) -> np.ndarray:
    """The reward table ``r[s, q, a]`` (float32) for the agent, absorbing states treated
    as :attr:`RewardConfig.absorbing` says; ``visited`` (default: all) bounds the max/min."""
    table = model.numpy_table()
    if absorbing == "learned":
        return table
    if absorbing != "bounds":
        raise ValueError(f"absorbing={absorbing!r}: expected one of {get_args(Absorbing)}")
    seen = table[visited] if visited is not None and visited.any() else table.ravel()
    table[:, product.accepting] = seen.max()
    table[:, product.sink] = seen.min()
    return table


def segment_returns(table: np.ndarray, segments: Segments, product: TabularProduct,
                    gamma: float = 0.99) -> np.ndarray:
    """``(N,)``: discounted return ``sum_t gamma^t r[s_t, q_t, a_t]`` of each segment."""
    rewards = np.asarray(table).reshape(-1)[segments.flat_sa(product)]
    returns: np.ndarray = rewards @ (gamma ** np.arange(segments.length))
    return returns


def preference_accuracy(returns: np.ndarray, prefs: Preferences) -> float:
    """Fraction of the strict pairs whose preferred segment has the strictly higher return.

    NaN when ``prefs`` has no strict pair.
    """
    strict = prefs.strict
    if not strict.any():
        return math.nan
    gap = returns[prefs.first[strict]] - returns[prefs.second[strict]]
    sign = 2.0 * prefs.label[strict] - 1.0
    return float(np.mean(sign * gap > 0))


@contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Torch's intra-op threads set to ``n`` inside the block (``None``: left as they are);
    small tensors train fastest on one, and two spin against the other jobs of a 2-core
    machine (a potential fit took 5x longer)."""
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class _Adam:
    """Adam (Kingma & Ba 2015) with coupled L2 on one parameter tensor.

    Written out because ``torch.optim.Adam`` imports ``torch._dynamo`` on its first
    step, which costs seconds, more than the whole training of a table takes. Torch's
    functional ``torch.optim.adam.adam`` does not (torch 2.13), but it raises on a step
    too large for float32 where this one lets the table overflow to inf, which
    :func:`train_reward` reports as a divergence with a hint (``--reward-lr``). Tested
    step by step against ``torch.optim.Adam`` in ``tests/test_reward_model.py``.
    """

    def __init__(self, param: torch.nn.Parameter, lr: float, weight_decay: float,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.param, self.lr, self.weight_decay, self.eps = param, lr, weight_decay, eps
        self.b1, self.b2 = betas
        self.m = torch.zeros_like(param)
        self.v = torch.zeros_like(param)
        self.t = 0

    def step(self, loss: torch.Tensor) -> None:
        """Back-propagate ``loss`` and take one step."""
        (grad,) = torch.autograd.grad(loss, self.param)
        with torch.no_grad():
            if self.weight_decay:
                grad = grad + self.weight_decay * self.param
            self.t += 1
            self.m.mul_(self.b1).add_(grad, alpha=1 - self.b1)
            self.v.mul_(self.b2).addcmul_(grad, grad, value=1 - self.b2)
            m_hat = self.m / (1 - self.b1 ** self.t)
            v_hat = self.v / (1 - self.b2 ** self.t)
            self.param.sub_(self.lr * m_hat / (v_hat.sqrt() + self.eps))


def _pair_loss(config: RewardConfig, r1: torch.Tensor, r2: torch.Tensor,
               label: torch.Tensor) -> torch.Tensor:
    if config.loss == "hinge":
        return hinge_loss(r1, r2, label, config.margin)
    return bt_loss(r1, r2, label)


def _non_finite(config: RewardConfig, epoch: int) -> RewardDivergedError:
    return RewardDivergedError(
        f"the reward model's {config.loss} loss became non-finite in epoch {epoch + 1} "
        f"(lr={config.lr}, margin={config.margin}, weight_decay={config.weight_decay}); "
        "lower lr (e.g. 10x), check the scores and the starting model for NaN/inf values, "
        "or use loss='hinge', which stays bounded")


def train_reward(
    product: TabularProduct,
    segments: Segments,
    prefs: Preferences,
    config: RewardConfig | None = None,
    model: TableReward | None = None,
    *,
    gamma: float = 0.99,
    seed: int = 0,
) -> RewardFit:
    """Fit a :class:`TableReward` to ``prefs`` over ``segments`` (mini-batched Adam).

    ``config.holdout`` of the pairs is held out for :attr:`RewardFit.heldout_accuracy`.
    Pass ``model`` (e.g. ``fit.model`` of an earlier round) to continue training
    it. ``gamma`` discounts the segment returns (use the agent's); ``seed`` seeds
    the hold-out split and the mini-batch order (no global seeding). Raises
    :class:`RlafError` if the loss becomes non-finite.
    """
    config = config or RewardConfig()
    n_sa = product.n_env_states * product.n_dfa_states * product.n_actions
    if model is None:
        model = TableReward.for_product(product)
    elif model.table.numel() != n_sa:
        raise ValueError(f"the model has {model.table.numel()} entries but this product has "
                        f"{n_sa} state-actions; pass a model made for this product")
    if len(prefs) and (max(prefs.first.max(), prefs.second.max()) >= segments.n
                       or min(prefs.first.min(), prefs.second.min()) < 0):
        raise ValueError(f"preferences index segments outside 0..{segments.n - 1}; "
                        "label the pairs of these segments")
    start = time.perf_counter()
    train, held = split(prefs, config.holdout, np.random.default_rng(seed))
    if config.loss == "hinge":
        train = train[train.strict]  # ties carry no hinge gradient: leave them out early
    flat = segments.flat_sa(product)
    visited = np.zeros(n_sa, dtype=bool)
    visited[flat.ravel()] = True

    with torch_threads(config.threads):
        idx = torch.from_numpy(flat)
        disc = gamma ** torch.arange(segments.length, dtype=model.table.dtype)
        first, second = torch.from_numpy(train.first), torch.from_numpy(train.second)
        label = torch.from_numpy(train.label).to(model.table.dtype)
        gen = torch.Generator().manual_seed(seed)
        opt = _Adam(model.table, config.lr, config.weight_decay)
        n_train = len(train)
        for epoch in range(config.epochs if n_train else 0):
            order = torch.randperm(n_train, generator=gen)
            total = torch.zeros(())
            for b in range(0, n_train, config.batch_size):
                pick = order[b:b + config.batch_size]
                r1 = model(idx[first[pick]]) @ disc
                r2 = model(idx[second[pick]]) @ disc
                loss = _pair_loss(config, r1, r2, label[pick])
                opt.step(loss)
                total += loss.detach() * pick.numel()
            # One check an epoch: a NaN poisons the table, so it is still there at the end.
            if not torch.isfinite(total):
                raise _non_finite(config, epoch)
            log.debug("reward epoch %d: %s loss %.4f", epoch + 1, config.loss,
                      float(total) / n_train)

        with torch.no_grad():
            returns_t = model(idx) @ disc  # every segment once, then index the pairs
            train_loss = (float(_pair_loss(config, returns_t[first], returns_t[second], label))
                          if n_train else 0.0)
    if not math.isfinite(train_loss):
        raise _non_finite(config, max(config.epochs - 1, 0))
    visited = visited.reshape(model.shape)
    table = export_table(model, product, config.absorbing, visited)
    if not np.isfinite(table).all():
        raise RewardDivergedError(
            f"the reward table has {int((~np.isfinite(table)).sum())} non-finite entries "
            "after training; lower lr, and start from a finite model")
    # Accuracy of what the agent gets: the exported table, not the raw model.
    returns = segment_returns(table, segments, product, gamma)
    fit = RewardFit(table=table, model=model, train_loss=train_loss,
                    heldout_accuracy=preference_accuracy(returns, held),
                    seconds=time.perf_counter() - start,
                    visited=visited)
    log.info("reward model: %d train pairs, loss %.4f, held-out accuracy %.3f, %.2f s",
             n_train, fit.train_loss, fit.heldout_accuracy, fit.seconds)
    return fit


def learn_reward(
    product: TabularProduct,
    rng: np.random.Generator,
    *,
    n_segments: int,
    length: int,
    n_pairs: int | None = None,
    weights: ScoreWeights | None = None,
    config: RewardConfig | None = None,
    coverage: bool = True,
    policy: np.ndarray | None = None,
    epsilon: float = 0.0,
    q_dfa: np.ndarray | None = None,
    model: TableReward | None = None,
    gamma: float = 0.99,
    seed: int = 0,
) -> tuple[RewardFit, Segments, Preferences]:
    """The static variant's whole reward stage: roll out, score, pair, train.

    ``n_segments`` segments of ``length`` steps (coverage starts and a random
    policy by default, DESIGN 5.1), scored by :func:`subtask_scores` (or
    :func:`combined_scores` when ``q_dfa`` is given), ``n_pairs`` random pairs
    (default ``10 * n_segments``), then :func:`train_reward`.
    """
    weights = weights or ScoreWeights()
    segments = rollout_segments(product, n_segments, length, rng, policy=policy,
                                coverage=coverage, epsilon=epsilon)
    scores = (subtask_scores(product, segments, weights) if q_dfa is None
              else combined_scores(product, segments, q_dfa, weights))
    prefs = preferences(scores, 10 * n_segments if n_pairs is None else n_pairs, rng)
    fit = train_reward(product, segments, prefs, config, model, gamma=gamma, seed=seed)
    return fit, segments, prefs
