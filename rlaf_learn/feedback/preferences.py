"""Preferences between segments, labelled by their scores (DESIGN 5).

Third stage of the RLAF reward pipeline: pairs of segments
(:mod:`rlaf_learn.feedback.trajectories`) are drawn at random and labelled by their
scores (:mod:`rlaf_learn.feedback.scoring`): the higher score is preferred, and equal
scores are a **tie**, kept as a tie. The reward model
(:mod:`rlaf_learn.feedback.reward_model`) then learns from the labels: the hinge loss
skips ties, Bradley-Terry fits them as probability 0.5. The relation "i is at
least as good as j iff ``score_i >= score_j``" is a total preorder, so the
labels of any set of pairs are consistent.

>>> import numpy as np
>>> p = label_by_score(np.array([3.0, 1.0, 3.0]), np.array([0, 1, 0]), np.array([1, 2, 2]))
>>> p.label.tolist()
[1.0, 0.0, 0.5]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rlaf_spec.errors import RlafError

__all__ = ["Preferences", "label_by_score", "preferences", "sample_pairs", "split"]

#: Label values: the first segment of the pair is preferred, the second is, a tie.
FIRST, SECOND, TIE = 1.0, 0.0, 0.5


@dataclass(frozen=True, eq=False)
class Preferences:
    """``P`` labelled pairs of segments, as arrays of the same length."""

    first: np.ndarray
    """``(P,)`` int64: index of the first segment of each pair."""
    second: np.ndarray
    """``(P,)`` int64: index of the second segment."""
    label: np.ndarray
    """``(P,)`` float: 1.0 the first is preferred, 0.0 the second, 0.5 a tie."""

    def __post_init__(self) -> None:
        shapes = {np.shape(self.first), np.shape(self.second), np.shape(self.label)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise ValueError(f"Preferences need three 1-D arrays of one length; got shapes "
                             f"{np.shape(self.first)}, {np.shape(self.second)}, "
                             f"{np.shape(self.label)}")

    def __len__(self) -> int:
        return int(self.label.shape[0])

    @property
    def strict(self) -> np.ndarray:
        """``(P,)`` bool: the pair is a strict preference (not a tie)."""
        return np.asarray(self.label != TIE)

    def __getitem__(self, index: slice | np.ndarray) -> Preferences:
        """The pairs at ``index`` (a slice, an index array or a boolean mask)."""
        return Preferences(self.first[index], self.second[index], self.label[index])


def sample_pairs(n_segments: int, n_pairs: int, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``n_pairs`` uniformly random ordered pairs of distinct segment indices."""
    if n_segments < 2:
        raise ValueError(f"need at least 2 segments to make pairs, got {n_segments}")
    if n_pairs < 0:
        raise ValueError(f"n_pairs={n_pairs} must be >= 0")
    first = rng.integers(n_segments, size=n_pairs)
    # An offset in 1..n-1 makes the second index uniform over the others.
    second = (first + rng.integers(1, n_segments, size=n_pairs)) % n_segments
    return first.astype(np.int64), second.astype(np.int64)


def label_by_score(scores: np.ndarray, first: np.ndarray, second: np.ndarray) -> Preferences:
    """Label each pair: the higher score is preferred, equal scores tie."""
    scores = np.asarray(scores, dtype=np.float64)
    if np.isnan(scores).any():
        raise RlafError(f"{int(np.isnan(scores).sum())} of {scores.size} scores are NaN; "
                        "check the scores (weights and the q_dfa table must be finite)")
    first, second = np.asarray(first, dtype=np.int64), np.asarray(second, dtype=np.int64)
    a, b = scores[first], scores[second]
    label = np.where(a > b, FIRST, np.where(a < b, SECOND, TIE))
    return Preferences(first, second, label)


def preferences(scores: np.ndarray, n_pairs: int, rng: np.random.Generator) -> Preferences:
    """``n_pairs`` random pairs of the scored segments, labelled by score."""
    first, second = sample_pairs(len(scores), n_pairs, rng)
    return label_by_score(scores, first, second)


def split(prefs: Preferences, holdout_fraction: float, rng: np.random.Generator
          ) -> tuple[Preferences, Preferences]:
    """``(train, heldout)``: a random ``holdout_fraction`` of the pairs held out."""
    if not 0.0 <= holdout_fraction < 1.0:
        raise ValueError(f"holdout_fraction={holdout_fraction} must be in [0, 1)")
    order = rng.permutation(len(prefs))
    k = int(round(holdout_fraction * len(prefs)))
    return prefs[np.sort(order[k:])], prefs[np.sort(order[:k])]
