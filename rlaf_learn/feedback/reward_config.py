"""How the reward model is trained: its settings, without importing torch.

Kept apart from :mod:`rlaf_learn.feedback.reward_model` so that the CLI can
offer these settings as flags (``--reward-lr``, ``--reward-epochs``, ...) and
a run that learns no reward never imports torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from rlaf_learn.settings import require_fields
from rlaf_spec.errors import RlafError

__all__ = ["Absorbing", "Gap", "Loss", "PotentialConfig", "Refit", "RewardConfig",
           "RewardDivergedError"]

Loss = Literal["hinge", "bt"]
Absorbing = Literal["bounds", "learned"]
Refit = Literal["new", "all"]
Gap = Literal["mean", "max"]


@dataclass(frozen=True)
class RewardConfig:
    """How the reward model is trained (one field per knob, checked on creation).

    The discount of the segment returns is the agent's, and the seed the run's:
    both are arguments of :func:`~rlaf_learn.feedback.reward_model.train_reward`.
    """

    loss: Loss = "hinge"
    """hinge: pairwise margin ranking loss on strict pairs (DESIGN 5); bt: Bradley-Terry
    cross-entropy, ties as 0.5."""
    margin: float = 1.0
    """Hinge margin m: the return gap a strict pair must show; it sets the reward scale."""
    lr: float = 0.05
    """Adam learning rate on the table entries."""
    epochs: int = 30
    """Passes over the preference pairs per fit."""
    batch_size: int = 512
    """Pairs per gradient step."""
    weight_decay: float = 0.0
    """L2 penalty toward 0 on the table (Adam's weight_decay); helps Bradley-Terry, whose
    loss keeps pushing separable pairs apart."""
    holdout: float = 0.1
    """Fraction of the pairs held out to report the preference accuracy."""
    absorbing: Absorbing = "bounds"
    """How the exported table treats the absorbing DFA states. bounds: every action in an
    accepting state gets the largest learned reward (of the visited state-actions) and
    every action in a rejecting sink the smallest; learned: the table as trained.
    Segments only compare finite stretches, so a loop near a subgoal can learn more
    reward per step than the accepting state it leads to, and an agent looking further
    ahead then circles instead of finishing (DESIGN 5.1, trap 2)."""
    threads: int | None = 1
    """Torch intra-op threads while training (restored after); None leaves torch's
    setting. The tensors are small, so one thread is the fastest."""

    def __post_init__(self) -> None:
        finite = {name: math.isfinite(getattr(self, name)) and getattr(self, name) >= 0
                  for name in ("margin", "lr", "weight_decay")}
        require_fields(self, {
            "loss": (self.loss in ("hinge", "bt"), "must be 'hinge' or 'bt'"),
            "margin": (finite["margin"], "must be a finite number >= 0"),
            "lr": (finite["lr"] and self.lr > 0, "must be a finite number > 0, e.g. 0.05"),
            "weight_decay": (finite["weight_decay"], "must be a finite number >= 0"),
            "epochs": (0 <= self.epochs <= 100_000, "must be in [0, 100000]"),
            "batch_size": (self.batch_size >= 1, "must be >= 1"),
            "holdout": (0.0 <= self.holdout < 1.0, "must be in [0, 1)"),
            "absorbing": (self.absorbing in ("bounds", "learned"),
                          "must be 'bounds' or 'learned'"),
            "threads": (self.threads is None or self.threads >= 1, "must be >= 1 or None"),
        })


class RewardDivergedError(RlafError):
    """The reward model's loss or table became non-finite; a smaller ``lr`` is the usual fix."""


@dataclass(frozen=True)
class PotentialConfig:
    """How the neural route's reward model, an MLP potential ``phi(s, q)``, is trained
    (:mod:`rlaf_learn.feedback.potential_model`); the loss, its margin, the L2 penalty and
    the hold-out come from :class:`RewardConfig`."""

    hidden: tuple[int, ...] = (128, 128)
    """Hidden layer widths of the MLP over the observation features and the one-hot DFA
    state. On IronSwordContinuous (500 coverage segments) the learned distance to the next
    subgoal was off by 2.6 steps on average with 2x128 and 100 epochs, 3.0 with 2x64 and
    150, 3.7 with 2x64 and 40."""
    lr: float = 1e-3
    """Adam learning rate."""
    epochs: int = 100
    """Passes over the preference pairs per fit."""
    batch_size: int = 256
    """Pairs per gradient step."""
    refit: Refit = "new"
    """How long a fit that continues from the last one's network trains (``dynamic``'s later
    rounds): "new", as many mini-batches as ``epochs`` passes over the round's new pairs,
    drawn from all pairs so far, so that every round costs about the same; "all", ``epochs``
    passes over all pairs, each round costlier than the last."""

    gap: Gap = "mean"
    """The env steps each further progress level is taken to cost in the potential (beyond
    the learned distance to the next subgoal), from the env's distances between subgoals
    (``subgoal_gap``): "mean", their mean (as ``online`` takes it); "max", the longest, so
    that reaching a subgoal never lowers the potential with the env's own distance (with
    the mean, a next leg longer than it makes the step onto the subgoal a loss). Measured
    (docs/results.md, "Sixth runs"): dynamic on 13 seeds of the three criterion tasks ended
    solved in 9 with "max", 7 with "mean"; solved in more evaluations on the warehouse
    (0.64 against 0.37 from 50,000 env steps on), as often elsewhere."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "hidden": (len(self.hidden) >= 1 and all(1 <= h <= 65_536 for h in self.hidden),
                       "must be one or more widths in [1, 65536]"),
            "lr": (math.isfinite(self.lr) and self.lr > 0, "must be a finite number > 0"),
            "epochs": (0 <= self.epochs <= 100_000, "must be in [0, 100000]"),
            "batch_size": (self.batch_size >= 1, "must be >= 1"),
            "refit": (self.refit in ("new", "all"), "must be 'new' or 'all'"),
            "gap": (self.gap in ("mean", "max"), "must be 'mean' or 'max'"),
        })
