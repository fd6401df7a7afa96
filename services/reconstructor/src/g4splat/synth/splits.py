"""Nested train/test splits over a camera path, following G4Splat's protocol.

G4Splat trains on 5, 10 or 15 of a scene's views and tests on the rest; here the largest
training set is spread evenly along the path, each smaller one is taken inside the next
larger (so 5 ⊂ 10 ⊂ 15), and every size shares one test set: the views outside the largest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class NestedSplits:
    """Training view indices per training-set size, and the shared test views.

    Attributes:
        train: size -> sorted view indices; test: sorted indices of every other view.
    """

    train: dict[int, tuple[int, ...]]
    test: tuple[int, ...]


def evenly_spaced(views: int, count: int) -> list[int]:
    """`count` indices in [0, views), the centres of `count` equal stretches of the path."""
    return [((2 * k + 1) * views) // (2 * count) for k in range(count)]


def nested_splits(views: int, counts: Sequence[int]) -> NestedSplits:
    """Training sets of every size in `counts` (increasing), nested, along a path of `views`.

    The smallest set is evenly spaced, snapped to the largest set's evenly spaced views;
    each next size adds the largest set's views farthest (along the path) from those chosen,
    the lowest index first among equals.

    Raises:
        ValueError: when counts are not increasing or the largest leaves no test view.
    """
    counts = list(counts)
    if not counts or counts != sorted(set(counts)) or counts[0] <= 0:
        raise ValueError(f"training-set sizes must be increasing and positive, got {counts}")
    if counts[-1] >= views:
        raise ValueError(f"{views} views leave no test view for {counts[-1]} training views")
    pool = evenly_spaced(views, counts[-1])
    chosen: list[int] = []
    for target in evenly_spaced(views, counts[0]):
        free = [p for p in pool if p not in chosen]
        chosen.append(min(free, key=lambda p: (abs(p - target), p)))
    train = {counts[0]: tuple(sorted(chosen))}
    for count in counts[1:]:
        while len(chosen) < count:
            free = [p for p in pool if p not in chosen]
            chosen.append(max(free, key=lambda p: (min(abs(p - c) for c in chosen), -p)))
        train[count] = tuple(sorted(chosen))
    largest = set(train[counts[-1]])
    return NestedSplits(train=train, test=tuple(i for i in range(views) if i not in largest))
