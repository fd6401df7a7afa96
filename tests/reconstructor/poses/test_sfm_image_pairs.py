from __future__ import annotations

import numpy as np

from g4splat.poses.image_pairs import kmeans, loop_closure_pairs, nearest_centroid, sequential_pairs, word_signatures


def test_sequential_pairs_match_colmaps_overlap_rule():
    plain = sequential_pairs(6, overlap=2, quadratic=False)
    assert plain == {(0, 1), (0, 2), (1, 2), (1, 3), (2, 3), (2, 4), (3, 4), (3, 5), (4, 5)}
    quadratic = sequential_pairs(20, overlap=3, quadratic=True)
    assert (0, 4) in quadratic and (0, 5) not in quadratic and (16, 19) in quadratic
    assert all(i < j < 20 for i, j in quadratic)


def test_kmeans_finds_separated_clusters():
    rng = np.random.default_rng(0)
    centres = rng.uniform(0, 100, (5, 8))
    points = np.concatenate([c + rng.normal(0, 1, (200, 8)) for c in centres])
    found = kmeans(points, 5, np.random.default_rng(1))
    labels = nearest_centroid(points, found)
    assert len(found) <= 5
    groups = [set(labels[i * 200 : (i + 1) * 200]) for i in range(5)]
    assert all(len(g) == 1 for g in groups), "each true cluster falls in one centroid"


def test_retrieval_links_a_revisit_far_apart_in_the_sequence():
    rng = np.random.default_rng(2)
    places = [rng.integers(0, 256, (300, 128)) for _ in range(6)]
    route = [0, 1, 2, 3, 4, 5, 0]  # the walk comes back to its start
    descriptors = [np.clip(places[p] + rng.normal(0, 6, (300, 128)), 0, 255).astype(np.uint8) for p in route]
    signatures = word_signatures(descriptors, words=64, seed=0)
    assert signatures.shape == (7, 64)
    np.testing.assert_allclose(np.linalg.norm(signatures, axis=1), 1.0)
    similarity = signatures @ signatures.T - 2 * np.eye(7)
    assert np.argmax(similarity[6]) == 0 and similarity[6, 0] > similarity[6, 1:6].max() + 0.15
    pairs = loop_closure_pairs(signatures, period=3, num_images=1)
    assert (0, 6) in pairs and len(pairs) == 2, "queries 0, 3 and 6; 0 and 6 find each other"
    assert sequential_pairs(7, 2, False).isdisjoint({(0, 6)}), "only retrieval closes the loop"


def test_images_without_descriptors_get_empty_signatures():
    signatures = word_signatures([np.zeros((0, 128)), np.ones((10, 128))], words=4)
    assert not signatures[0].any()
