"""Seeded k-means (k-means++ seeding, Lloyd iterations) on small feature vectors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KMeansResult:
    """Attributes:
    centres: [K, D] cluster centres (K may be below the k asked for when the data has fewer
        distinct points).
    labels: [N] index of each sample's nearest centre.
    """

    centres: np.ndarray
    labels: np.ndarray


def _nearest(samples: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d2 = (samples**2).sum(1)[:, None] - 2.0 * samples @ centres.T + (centres**2).sum(1)[None]
    labels = np.argmin(d2, axis=1)
    return labels, np.maximum(d2[np.arange(len(samples)), labels], 0.0)


def kmeans(samples: np.ndarray, k: int, *, seed: int, iterations: int = 30) -> KMeansResult:
    """Cluster `samples` into at most `k` groups.

    Args:
        samples: [N, D] float, N >= 1.
        k: clusters asked for, >= 1.
        seed: seeds the k-means++ draws; the same inputs and seed give the same result.
        iterations: Lloyd steps at most (stops early once labels no longer change).
    Returns:
        KMeansResult; an emptied cluster keeps its previous centre.
    """
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim != 2 or len(x) == 0:
        raise ValueError(f"samples must be [N, D] with N >= 1, got {x.shape}")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    rng = np.random.default_rng(seed)
    centres = [x[rng.integers(len(x))]]
    d2 = ((x - centres[0]) ** 2).sum(1)
    while len(centres) < k and d2.sum() > 0:
        nxt = x[rng.choice(len(x), p=d2 / d2.sum())]
        centres.append(nxt)
        d2 = np.minimum(d2, ((x - nxt) ** 2).sum(1))
    c = np.stack(centres)
    labels, _ = _nearest(x, c)
    for _ in range(iterations):
        counts = np.bincount(labels, minlength=len(c))
        sums = np.zeros_like(c)
        np.add.at(sums, labels, x)
        filled = counts > 0
        c[filled] = sums[filled] / counts[filled, None]
        new_labels, _ = _nearest(x, c)
        if np.array_equal(new_labels, labels):
            break
        labels = new_labels
    return KMeansResult(centres=c, labels=labels)


def assign(samples: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """[N] index of the nearest of `centres` [K, D] for each of `samples` [N, D]."""
    return _nearest(np.asarray(samples, dtype=np.float64), np.asarray(centres, dtype=np.float64))[0]
