"""Plane masks from a synthetic normal map with three planes, and the k-means under them."""

from __future__ import annotations

import numpy as np

from g4splat.planes.config import NormalClusterConfig
from g4splat.planes.kmeans import kmeans
from g4splat.planes.plane_masks import NO_PLANE, cluster_normals, cut_by_instances, filter_sizes, plane_masks

H, W = 120, 160
CONFIG = NormalClusterConfig()


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def three_plane_normals(seed: int = 0):
    """Camera-frame normals of a room corner: left wall, right wall, floor; plus a small patch
    (under 1% of the image) with its own normal, and NaN where nothing is known."""
    rng = np.random.default_rng(seed)
    regions = np.zeros((H, W), int)
    cols = np.arange(W)[None, :].repeat(H, 0)
    rows = np.arange(H)[:, None].repeat(W, 1)
    regions[cols >= W // 2] = 1
    regions[rows >= 80] = 2
    normals = np.stack([unit([0.7, 0, -0.7]), unit([-0.7, 0, -0.7]), unit([0, -1, -0.2])])[regions]
    normals = normals + rng.normal(0, 0.03, normals.shape)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    normals[10:18, 10:18] = unit([0.0, 0.0, -1.0])  # 64 px < 1% of 19200
    normals[:4, :] = np.nan
    return normals, regions


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_kmeans_is_seeded_and_finds_separated_clusters():
    rng = np.random.default_rng(0)
    centres = np.array([[0, 0], [5, 5], [-5, 5]], float)
    x = np.concatenate([c + rng.normal(0, 0.2, (200, 2)) for c in centres])
    a = kmeans(x, 3, seed=1)
    b = kmeans(x, 3, seed=1)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert sorted(np.bincount(a.labels).tolist()) == [200, 200, 200]
    found = sorted(map(tuple, np.round(a.centres)))
    assert found == sorted(map(tuple, centres))
    assert len(kmeans(np.ones((10, 2)), 4, seed=0).centres) == 1, "no more clusters than distinct points"


def test_filter_sizes_scale_with_the_image():
    config = NormalClusterConfig()
    assert filter_sizes((480, 640), config) == (3, 9)
    assert filter_sizes((960, 1280), config) == (7, 18)
    assert filter_sizes((120, 160), config) == (3, 9), "small images keep the sizes"


def test_clusters_split_by_kmeans_are_merged_back_by_cosine():
    normals, regions = three_plane_normals()
    valid = np.isfinite(normals).all(-1)
    labels, centres = cluster_normals(normals, valid, CONFIG, seed=0)
    # 8 k-means clusters over three directions (and the small patch, when among the 6 kept)
    # merge back into one group per direction: no two kept centres are parallel any more.
    assert len(centres) in (3, 4)
    cosines = centres @ centres.T
    assert np.all(cosines[~np.eye(len(centres), dtype=bool)] < 0.95)
    assert np.all(labels[~valid] == NO_PLANE)
    valid[10:18, 10:18] = False  # the patch
    for r in range(3):
        _, counts = np.unique(labels[(regions == r) & valid], return_counts=True)
        assert counts.max() > 0.99 * counts.sum(), "each plane is one cluster"
    assert len({np.bincount(labels[(regions == r) & valid]).argmax() for r in range(3)}) == 3


def test_three_planes_are_found_and_the_small_patch_dropped():
    normals, regions = three_plane_normals()
    whole_image = np.ones((1, H, W), bool)
    masks = plane_masks(normals, whole_image, CONFIG, seed=0)
    assert masks.count == 3
    assert masks.labels.dtype == np.int16
    for r, expected in enumerate([unit([0.7, 0, -0.7]), unit([-0.7, 0, -0.7]), unit([0, -1, -0.2])]):
        region = (regions == r) & np.isfinite(normals).all(-1)
        best = max(range(masks.count), key=lambda i: iou(masks.mask(i), region))
        assert iou(masks.mask(best), region) > 0.9
        assert masks.normals[best] @ expected > 0.99
    # The patch (under 1% of the image) is no plane; the median blur may round its corners.
    assert np.all(masks.labels[11:17, 11:17] == NO_PLANE)
    assert list(masks.areas) == sorted(masks.areas, reverse=True)
    again = plane_masks(normals, whole_image, CONFIG, seed=0)
    np.testing.assert_array_equal(masks.labels, again.labels)


def test_instance_masks_cut_a_normal_cluster_into_two_planes():
    normals, regions = three_plane_normals()
    # Two instances split the floor (one normal) into a left and a right surface.
    left = np.zeros((H, W), bool)
    left[:, : W // 2] = True
    masks = plane_masks(normals, np.stack([left, ~left]), CONFIG, seed=0)
    floor_labels = set(np.unique(masks.labels[regions == 2]).tolist()) - {NO_PLANE}
    assert len(floor_labels) == 2
    assert masks.count == 4


def test_overlapping_instances_larger_wins_and_small_intersections_drop():
    components = np.zeros((H, W), np.int32)
    big = np.ones((H, W), bool)
    small = np.zeros((H, W), bool)
    small[:40, :40] = True
    tiny = np.zeros((H, W), bool)
    tiny[:5, :5] = True
    labels = cut_by_instances(components, np.stack([tiny, small, big]), min_pixels=100, max_planes=10)
    assert set(np.unique(labels).tolist()) == {0}, "the whole-image instance paints over the others"
    labels = cut_by_instances(components, np.stack([small, tiny]), min_pixels=100, max_planes=10)
    assert (labels == 0).sum() == 1600 and (labels == NO_PLANE).sum() == H * W - 1600
    capped = cut_by_instances(
        np.arange(H * W).reshape(H, W) // (H * W // 8), big[None], min_pixels=1, max_planes=3
    )
    assert set(np.unique(capped).tolist()) == {NO_PLANE, 0, 1, 2}


def test_smoothing_keeps_a_rippled_wall_one_plane():
    """Stereo charts copy texture into depth: normals of one wall ripple by +-25 degrees in a
    diagonal stripe pattern. Smoothed, the wall is one plane; raw, k-means splits it."""
    rng = np.random.default_rng()
    rows, cols = np.mgrid[0:H, 0:W]
    phase = rng.uniform(0, 2 * np.pi)
    tilt = np.radians(25.0) * np.sin(2 * np.pi * (rows + cols) / 9.0 + phase)
    normals = np.stack([np.sin(tilt), np.zeros_like(tilt), -np.cos(tilt)], axis=-1)
    instances = np.ones((1, H, W), bool)
    smoothed = plane_masks(normals, instances, CONFIG, seed=int(rng.integers(1 << 30)))
    raw = plane_masks(normals, instances, CONFIG.model_copy(update={"normal_smoothing": 0.0}), seed=0)
    assert smoothed.count == 1 and (smoothed.labels == 0).mean() > 0.9
    assert raw.count != 1 or (raw.labels == 0).mean() < 0.6
    assert np.allclose(smoothed.normals[0], [0.0, 0.0, -1.0], atol=0.05)
