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

# Few distinct values, so that ties are common; any float too (infinities, -0.0 == 0.0).
SCORES = st.lists(st.one_of(st.sampled_from([-2.0, 0.0, -0.0, 0.5, 1.0, 3.0, 1e9]),
                            st.floats(allow_nan=False)), min_size=1, max_size=9)


def _by_hand(x: float, y: float) -> float:
    """The label of the pair (x, y) by the rule of DESIGN 5: higher preferred, ties tie."""
    if x > y:
        return 1.0
    if x < y:
        return 0.0
    return 0.5


@settings(max_examples=200, deadline=None)
@given(scores=SCORES)
def test_labels_agree_with_a_plain_comparison_and_form_a_total_preorder(
        scores: list[float]) -> None:
    n = len(scores)
    pairs = [(i, j) for i in range(n) for j in range(n)]
    first, second = (np.array(c, dtype=np.int64) for c in zip(*pairs, strict=True))
    got = label_by_score(np.array(scores), first, second).label.tolist()
    label = dict(zip(pairs, got, strict=True))
    for i, j in pairs:
        assert label[i, j] == _by_hand(scores[i], scores[j]), (scores[i], scores[j])

    # "i at least as good as j": a total preorder, whatever the scores.
    def geq(i: int, j: int) -> bool:
        return label[i, j] >= 0.5

    for i, j in pairs:
        assert geq(i, i)  # reflexive
        assert geq(i, j) or geq(j, i)  # total
        assert label[j, i] == 1.0 - label[i, j]  # swapping a pair swaps its label
        if label[i, j] == 0.5:
            assert label[j, i] == 0.5  # ties are symmetric
    for i, j, k in itertools.product(range(n), repeat=3):
        if geq(i, j) and geq(j, k):
            assert geq(i, k)  # transitive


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
    with pytest.raises(ValueError, match="at least 2"):
        sample_pairs(1, 3, np.random.default_rng(0))


def test_labels_and_nan_scores() -> None:
    scores = [1.0, 1.0, 2.0]
    prefs = preferences(np.array(scores), 100, np.random.default_rng(1))
    expect = [_by_hand(scores[i], scores[j])
              for i, j in zip(prefs.first.tolist(), prefs.second.tolist(), strict=True)]
    assert prefs.label.tolist() == expect
    assert prefs.strict.tolist() == [x != 0.5 for x in expect]
    assert {0.0, 0.5, 1.0} <= set(expect)  # both orders and the tie occur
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
