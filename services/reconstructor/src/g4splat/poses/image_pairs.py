"""Which image pairs SfM matches when there are too many for every pair.

Sequential pairs link each image to the next few in capture order (COLMAP's sequential
matcher); loop-closure pairs link images that look alike but lie far apart in the sequence,
found by image retrieval: a bag of visual words (Sivic & Zisserman, ICCV 2003) with tf-idf
weights, its vocabulary clustered from the scene's own SIFT descriptors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_VOCABULARY_SAMPLE = 20_000
"""Descriptors the vocabulary is clustered from (a random subset when there are more)."""
_KMEANS_ITERATIONS = 8
_ASSIGN_BLOCK = 8192


def sequential_pairs(count: int, overlap: int, quadratic: bool) -> set[tuple[int, int]]:
    """Pairs (i, j), i < j, of images `count` long in capture order.

    Each image is paired with the `overlap` images after it; with `quadratic`, also with the
    images 2^k after it for k < overlap (COLMAP's `quadratic_overlap`).
    """
    pairs: set[tuple[int, int]] = set()
    for i in range(count):
        steps = set(range(1, overlap + 1))
        if quadratic:
            steps |= {2**k for k in range(overlap)}
        pairs |= {(i, i + s) for s in steps if i + s < count}
    return pairs


def word_signatures(descriptors: Sequence[np.ndarray], words: int, seed: int = 0) -> np.ndarray:
    """Bag-of-words signature of each image.

    Args:
        descriptors: per image, [M_i, D] descriptors (SIFT: D = 128, uint8 or float).
        words: vocabulary size (k-means clusters); capped by the number of descriptors.
        seed: seeds the descriptor sample and k-means.
    Returns:
        [N, words'] tf-idf weighted histograms, each L2-normalised (zero rows for images
        without descriptors); words' <= words.
    """
    rng = np.random.default_rng(seed)
    arrays = [np.asarray(d, dtype=np.float32) for d in descriptors]
    present = [a for a in arrays if len(a)]
    if not present:
        return np.zeros((len(arrays), 1))
    stacked = np.concatenate(present, axis=0)
    sample = stacked[rng.choice(len(stacked), min(len(stacked), _VOCABULARY_SAMPLE), replace=False)]
    centroids = kmeans(sample, min(words, len(sample)), rng)
    k = len(centroids)
    counts = np.zeros((len(arrays), k))
    for i, a in enumerate(arrays):
        if len(a):
            counts[i] = np.bincount(nearest_centroid(a, centroids), minlength=k)
    document_frequency = (counts > 0).sum(axis=0)
    idf = np.log(len(arrays) / np.maximum(document_frequency, 1))
    weighted = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1) * idf
    norms = np.linalg.norm(weighted, axis=1, keepdims=True)
    return weighted / np.where(norms > 0, norms, 1.0)


def nearest_centroid(points: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """[N] index of the nearest of `centroids` [K, D] (Euclidean) for each of `points` [N, D]."""
    c = np.asarray(centroids, dtype=np.float32)
    c_sq = (c * c).sum(axis=1)
    out = np.empty(len(points), dtype=np.int64)
    for start in range(0, len(points), _ASSIGN_BLOCK):
        block = np.asarray(points[start : start + _ASSIGN_BLOCK], dtype=np.float32)
        # |x - c|^2 = |x|^2 - 2 x.c + |c|^2; |x|^2 does not change the argmin.
        out[start : start + len(block)] = np.argmin(c_sq - 2.0 * block @ c.T, axis=1)
    return out


def kmeans(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """[k', D] centroids (k' <= k) of Lloyd's k-means on `points` [N, D], seeded by k-means++
    (Arthur & Vassilvitskii, 2007); clusters that empty out are dropped."""
    x = np.asarray(points, dtype=np.float32)
    chosen = [int(rng.integers(len(x)))]
    nearest = ((x - x[chosen[0]]) ** 2).sum(axis=1)
    for _ in range(min(k, len(x)) - 1):
        total = nearest.sum()
        if total <= 0:
            break
        chosen.append(int(rng.choice(len(x), p=nearest / total)))
        nearest = np.minimum(nearest, ((x - x[chosen[-1]]) ** 2).sum(axis=1))
    centroids = x[chosen]
    for _ in range(_KMEANS_ITERATIONS):
        label = nearest_centroid(x, centroids)
        order = np.argsort(label, kind="stable")
        used, starts = np.unique(label[order], return_index=True)
        sums = np.add.reduceat(x[order], starts, axis=0)
        centroids = sums / np.bincount(label)[used][:, None]
    return centroids


def loop_closure_pairs(signatures: np.ndarray, period: int, num_images: int) -> set[tuple[int, int]]:
    """Pairs (i, j), i < j: every `period`-th image with its `num_images` most similar others.

    Args:
        signatures: [N, W] L2-normalised signatures (`word_signatures`), in capture order.
        period: query every this many images, starting with the first.
        num_images: neighbours per query, by cosine similarity (ties to the earlier image).
    """
    n = len(signatures)
    pairs: set[tuple[int, int]] = set()
    for query in range(0, n, period):
        similarity = signatures @ signatures[query]
        similarity[query] = -np.inf
        order = np.argsort(-similarity, kind="stable")[: min(num_images, n - 1)]
        pairs |= {(min(query, int(j)), max(query, int(j))) for j in order}
    return pairs
