"""The candidate search with symmetric variants (issue 15): each sample's K
candidates keep a quota in every other variant, each quota the exact nearest
transitions there, against a brute-force numpy search on random descriptors."""
from __future__ import annotations

import numpy as np
import pytest

from videosprites.errors import ParameterError
from videosprites.similarity import prune
from videosprites.similarity.candidates import variant_candidates, variant_quota


def _library(rng, per_variant: int, variants: int):
    """Random descriptors of ``variants`` blocks of ``per_variant`` samples, runs of 7 frames."""
    n = per_variant * variants
    has_next = (np.arange(n) % 7 != 6) & (np.arange(n) % per_variant != per_variant - 1)
    desc = rng.normal(size=(n, 5)).astype(np.float32)
    return desc, has_next, np.repeat(np.arange(variants, dtype=np.uint8), per_variant)


def _brute(desc, has_next, i, pool, k):
    """The k nearest transitions i→j with j in ``pool`` (float64 distances)."""
    j = pool[(pool > 0) & has_next[np.maximum(pool - 1, 0)] & (pool != i + 1)]
    d = ((desc[i] - desc[j - 1]) ** 2).sum(axis=1, dtype=np.float64) + \
        ((desc[i + 1] - desc[j]) ** 2).sum(axis=1, dtype=np.float64)
    return set(j[np.argsort(d, kind="stable")[:k]].tolist())


def test_quota_splits_k_between_the_own_variant_and_each_other():
    assert variant_quota(300, 1) == (300, 0)
    assert variant_quota(300, 8) == (153, 21)
    assert variant_quota(144, 2) == (72, 72)
    assert variant_quota(5, 8) == (5, 0)        # too few to share
    for k in (8, 50, 299):
        own, other = variant_quota(k, 8)
        assert own + 7 * other == k and other >= 1


def test_one_variant_is_the_plain_descriptor_search():
    rng = np.random.default_rng(0)
    desc, has_next, variant = _library(rng, 90, 1)
    got = variant_candidates(desc, has_next, variant, 12)
    want = prune.candidate_transitions(desc, has_next, 12)
    assert all(np.array_equal(g, w) for g, w in zip(got, want))


def test_each_variant_gets_its_quota_of_exact_nearest_transitions():
    rng = np.random.default_rng(1)
    per, variants, k = 70, 4, 16
    desc, has_next, variant = _library(rng, per, variants)
    indptr, indices = variant_candidates(desc, has_next, variant, k)
    own, other = variant_quota(k, variants)
    assert other >= 1
    for i in range(desc.shape[0]):
        row = indices[indptr[i]:indptr[i + 1]].astype(np.int64)
        if not has_next[i]:
            assert row.size == 0
            continue
        assert np.all(np.diff(row) > 0) and (i + 1) not in row and has_next[row - 1].all()
        for b in range(variants):
            chosen = set(row[variant[row] == b].tolist())
            pool = np.flatnonzero(variant == b)
            assert chosen == _brute(desc, has_next, i, pool, own if b == variant[i] else other)
    assert indptr[-1] == has_next.sum() * k
    with pytest.raises(ParameterError, match="whole number"):
        variant_candidates(desc, has_next, variant, 0)
