"""Tests of the fixed benchmark splits."""

from __future__ import annotations

import pytest

from evl_bench.world.splits import SPLITS, split_of, split_seeds


def test_sizes_match_the_paper() -> None:
    assert {name: len(seeds) for name, seeds in SPLITS.items()} == {"train": 61, "val": 11, "test": 18}


def test_splits_are_disjoint_and_unique() -> None:
    all_seeds = [s for seeds in SPLITS.values() for s in seeds]
    assert len(all_seeds) == len(set(all_seeds)) == 90


def test_documented_seed_ranges() -> None:
    assert split_seeds("train") == list(range(1000, 1061))
    assert split_seeds("val") == list(range(2000, 2011))
    assert split_seeds("test") == list(range(3000, 3018))


def test_split_seeds_returns_a_copy() -> None:
    split_seeds("val").append(1)
    assert len(split_seeds("val")) == 11


def test_unknown_split_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="unknown split 'validation'.*'test', 'train', 'val'"):
        split_seeds("validation")


def test_split_of() -> None:
    assert split_of(1060) == "train" and split_of(2000) == "val" and split_of(3017) == "test"
    assert split_of(3018) is None
