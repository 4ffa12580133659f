"""Preferences by score: a consistent total preorder, ties kept, seeded pairs and splits."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlaf_learn.feedback.preferences import (
    Preferences,
    label_by_score,
    preferences,
    sample_pairs,
    split,
)
from rlaf_spec.errors import RlafError

# Few distinct values, so that ties are common.
SCORES = st.lists(st.sampled_from([-2.0, 0.0, 0.5, 1.0, 3.0, 1e9]), min_size=1, max_size=9)


@settings(max_examples=200, deadline=None)
@given(scores=SCORES)
def test_score_relation_is_a_total_preorder(scores: list[float]) -> None:
    n = len(scores)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    label = label_by_score(np.array(scores), i, j).label.reshape(n, n)
    geq = label >= 0.5  # i is at least as good as j
    strict = label == 1.0
    assert set(np.unique(label)) <= {0.0, 0.5, 1.0}
    assert geq.diagonal().all()  # reflexive
    assert (geq | geq.T).all()  # complete
    for a, b, c in itertools.product(range(n), repeat=3):
        if geq[a, b] and geq[b, c]:
            assert geq[a, c]  # transitive
    assert not (strict & strict.T).any()  # antisymmetric on strict preferences
    assert np.array_equal(label, 1.0 - label.T)  # swapping a pair swaps its label
    s = np.array(scores)
    assert np.array_equal(geq, s[:, None] >= s[None, :])  # agrees with the scores
    assert np.array_equal(label == 0.5, s[:, None] == s[None, :])  # ties are ties


@settings(max_examples=50, deadline=None)
@given(n=st.integers(2, 50), n_pairs=st.integers(0, 300), seed=st.integers(0, 2**32 - 1))
def test_sample_pairs_are_distinct_and_in_range(n: int, n_pairs: int, seed: int) -> None:
    first, second = sample_pairs(n, n_pairs, np.random.default_rng(seed))
    assert first.shape == second.shape == (n_pairs,)
    assert first.dtype == second.dtype == np.int64
    assert (first != second).all()
    assert ((first >= 0) & (first < n) & (second >= 0) & (second < n)).all()


def test_sample_pairs_cover_all_ordered_pairs_and_repeat_by_seed() -> None:
    first, second = sample_pairs(5, 2000, np.random.default_rng(0))
    assert len(set(zip(first.tolist(), second.tolist(), strict=True))) == 20
    again = sample_pairs(5, 2000, np.random.default_rng(0))
    assert np.array_equal(first, again[0]) and np.array_equal(second, again[1])
    with pytest.raises(RlafError, match="at least 2"):
        sample_pairs(1, 3, np.random.default_rng(0))


def test_labels_and_nan_scores() -> None:
    prefs = preferences(np.array([1.0, 1.0, 2.0]), 100, np.random.default_rng(1))
    s = np.array([1.0, 1.0, 2.0])
    expect = np.where(s[prefs.first] > s[prefs.second], 1.0,
                      np.where(s[prefs.first] < s[prefs.second], 0.0, 0.5))
    assert np.array_equal(prefs.label, expect)
    assert np.array_equal(prefs.strict, expect != 0.5)
    with pytest.raises(RlafError, match="check the scores"):
        label_by_score(np.array([0.0, np.nan]), np.array([0]), np.array([1]))
    with pytest.raises(ValueError, match="one length"):
        Preferences(np.zeros(2, dtype=np.int64), np.zeros(3, dtype=np.int64), np.zeros(2))


@settings(max_examples=40, deadline=None)
@given(n_pairs=st.integers(0, 200), fraction=st.floats(0.0, 0.9), seed=st.integers(0, 1000))
def test_split_partitions_the_pairs(n_pairs: int, fraction: float, seed: int) -> None:
    prefs = preferences(np.arange(10.0) % 3, n_pairs, np.random.default_rng(seed))
    train, held = split(prefs, fraction, np.random.default_rng(seed))
    assert len(train) + len(held) == n_pairs
    assert len(held) == round(fraction * n_pairs)
    rows = sorted(zip(prefs.first.tolist(), prefs.second.tolist(), prefs.label.tolist(),
                      strict=True))
    parts = [zip(p.first.tolist(), p.second.tolist(), p.label.tolist(), strict=True)
             for p in (train, held)]
    assert sorted(itertools.chain(*parts)) == rows
