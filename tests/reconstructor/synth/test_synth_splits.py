from __future__ import annotations

import itertools

import numpy as np
import pytest

from g4splat.synth.splits import evenly_spaced, nested_splits


def _check_protocol(views: int, counts: tuple[int, ...]) -> None:
    s = nested_splits(views, counts)
    assert sorted(s.train) == list(counts)
    for count in counts:
        train = s.train[count]
        assert len(train) == len(set(train)) == count
        assert set(train).isdisjoint(s.test)
        assert all(0 <= i < views for i in train)
    for small, large in itertools.pairwise(counts):
        assert set(s.train[small]) < set(s.train[large])
    assert len(s.test) == views - counts[-1]
    assert set(s.test) | set(s.train[counts[-1]]) == set(range(views))


def test_paper_protocol_on_100_views():
    _check_protocol(100, (5, 10, 15))
    s = nested_splits(100, (5, 10, 15))
    assert len(s.test) == 85
    gaps = np.diff(s.train[5])
    assert gaps.min() == gaps.max() == 20, "the 5 views are evenly spread along the path"
    assert np.diff(s.train[15]).max() - np.diff(s.train[15]).min() <= 1


@pytest.mark.parametrize("views", [16, 20, 37, 100, 250])
@pytest.mark.parametrize("counts", [(5, 10, 15), (3, 15), (1, 2, 4, 8)])
def test_protocol_holds_for_other_sizes(views, counts):
    _check_protocol(views, counts)


def test_smaller_sets_stay_spread():
    s = nested_splits(100, (5, 10, 15))
    gaps = np.diff(s.train[10])
    assert gaps.max() <= 2.2 * 100 / 10


def test_evenly_spaced_centres():
    assert evenly_spaced(100, 5) == [10, 30, 50, 70, 90]
    assert evenly_spaced(10, 10) == list(range(10))


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError):
        nested_splits(15, (5, 10, 15))
    with pytest.raises(ValueError):
        nested_splits(100, (10, 5))
