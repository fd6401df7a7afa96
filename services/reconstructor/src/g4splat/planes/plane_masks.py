"""Per-view 2D plane masks: normal clusters cut by instance masks (G4Splat Sec. 3.1).

A view's normal map is clustered by k-means; each kept cluster is cleaned (median blur,
opening, small components dropped) and split into 8-connected components; those components
are then cut by the instance masks of a segmentation backend, so that two surfaces with one
normal (a table top and the floor) become two planes. The result is a label map per view.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from g4splat.planes.config import NormalClusterConfig
from g4splat.planes.kmeans import assign, kmeans

NO_PLANE = -1
"""Label of pixels that belong to no plane."""


@dataclass(frozen=True)
class PlaneMasks:
    """The local planes of one view.

    Attributes:
        labels: [H, W] int16; 0..P-1 the local plane of each pixel, NO_PLANE (-1) elsewhere.
            Planes are numbered by decreasing area.
        normals: [P, 3] unit mean normal of each plane, in the normal map's frame.
        areas: [P] pixel count of each plane.
    """

    labels: np.ndarray
    normals: np.ndarray
    areas: np.ndarray

    @property
    def count(self) -> int:
        return len(self.areas)

    def mask(self, local_id: int) -> np.ndarray:
        """[H, W] bool pixels of plane `local_id`."""
        return self.labels == local_id


def valid_normals(normals: np.ndarray) -> np.ndarray:
    """[H, W] bool: finite normals of non-zero length."""
    finite = np.isfinite(normals).all(axis=-1)
    return finite & (np.linalg.norm(np.nan_to_num(normals), axis=-1) > 1e-6)


def cluster_normals(
    normals: np.ndarray, valid: np.ndarray, config: NormalClusterConfig, *, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """k-means of the normals; the largest clusters kept, near-parallel ones merged.

    Args:
        normals: [H, W, 3] unit normals (any frame).
        valid: [H, W] bool pixels to cluster.
        config: k (`initial_clusters`), how many to keep, the merge cosine.
        seed: seeds the k-means.
    Returns:
        labels: [H, W] int16, the kept cluster of each pixel (0 = largest) or NO_PLANE.
        centres: [C, 3] unit centre of each kept cluster (after merging, size-weighted).
    """
    h, w = valid.shape
    labels = np.full((h, w), NO_PLANE, dtype=np.int16)
    samples = normals[valid].astype(np.float64)
    if len(samples) == 0:
        return labels, np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    fit_on = samples if len(samples) <= config.kmeans_samples else samples[
        rng.choice(len(samples), config.kmeans_samples, replace=False)
    ]
    result = kmeans(fit_on, config.initial_clusters, seed=seed, iterations=config.kmeans_iterations)
    pixel_cluster = assign(samples, result.centres)
    counts = np.bincount(pixel_cluster, minlength=len(result.centres))
    order = [int(i) for i in np.argsort(-counts, kind="stable") if counts[i] > 0]
    centres = result.centres / np.maximum(np.linalg.norm(result.centres, axis=1, keepdims=True), 1e-12)
    # Greedy merge in size order: a cluster joins the first larger cluster it is parallel to.
    # We merge before keeping the largest groups; the released code keeps the 6 largest
    # clusters first, which cuts holes in a wall whose normals k-means split three ways.
    group_of: dict[int, int] = {}
    groups: list[int] = []
    for cluster in order:
        target = next((g for g in groups if centres[g] @ centres[cluster] > config.merge_cosine), None)
        if target is None:
            groups.append(cluster)
            target = cluster
        group_of[cluster] = target
    group_sizes = {g: sum(counts[c] for c, t in group_of.items() if t == g) for g in groups}
    groups.sort(key=lambda g: -group_sizes[g])
    groups = groups[: config.kept_clusters]
    group_of = {c: g for c, g in group_of.items() if g in groups}
    index_of_group = {g: i for i, g in enumerate(groups)}
    lut = np.full(len(result.centres), NO_PLANE, dtype=np.int16)
    for cluster, group in group_of.items():
        lut[cluster] = index_of_group[group]
    labels[valid] = lut[pixel_cluster]
    merged = np.zeros((len(groups), 3))
    for cluster, group in group_of.items():
        merged[index_of_group[group]] += counts[cluster] * centres[cluster]
    merged /= np.maximum(np.linalg.norm(merged, axis=1, keepdims=True), 1e-12)
    return labels, merged


def filter_sizes(shape: tuple[int, int], config: NormalClusterConfig) -> tuple[int, int]:
    """(median blur side (odd), opening side) for an image of `shape`: the configured sizes,
    scaled up by its longer side / `config.reference_side` when that exceeds 1. Smaller images
    keep them: a thinner opening lets slivers along creases through as planes."""
    scale = max(1.0, max(shape) / config.reference_side)
    blur = max(1, round(config.median_blur * scale))
    return blur + (blur % 2 == 0), max(1, round(config.opening * scale))


def clean_components(mask: np.ndarray, config: NormalClusterConfig, min_pixels: int) -> list[np.ndarray]:
    """The 8-connected components of one cluster mask, cleaned.

    Median blur, binarise, square opening (filter sizes scaled by `filter_sizes`), then
    components of at least `min_pixels`.

    Args:
        mask: [H, W] bool.
    Returns:
        [H, W] bool masks, largest first.
    """
    blur, opening = filter_sizes(mask.shape, config)
    image = mask.astype(np.uint8) * 255
    if blur > 1:
        image = cv2.medianBlur(image, blur)
    binary = (image > 127).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (opening, opening))
    binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, kernel)
    count, components, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    sizes = stats[1:, cv2.CC_STAT_AREA]
    keep = [i + 1 for i in np.argsort(-sizes, kind="stable") if sizes[i] >= min_pixels]
    return [components == i for i in keep]


def smooth_normals(normals: np.ndarray, valid: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-smoothed unit normals over the valid pixels (normalised convolution).

    Args:
        normals: [H, W, 3] unit normals; values outside `valid` are ignored.
        valid: [H, W] bool.
        sigma: standard deviation in pixels; 0 returns the normals unchanged.
    Returns:
        [H, W, 3] unit normals where `valid`, NaN elsewhere.
    """
    if sigma <= 0:
        return normals
    from scipy.ndimage import gaussian_filter

    weights = valid.astype(np.float64)
    summed = np.stack(
        [gaussian_filter(np.where(valid, normals[..., i], 0.0), sigma) for i in range(3)], axis=-1
    )
    out = summed / np.maximum(np.linalg.norm(summed, axis=-1, keepdims=True), 1e-12)
    out[~valid | (gaussian_filter(weights, sigma) <= 0)] = np.nan
    return out


def normal_components(
    normals: np.ndarray, valid: np.ndarray, config: NormalClusterConfig, *, seed: int
) -> np.ndarray:
    """Every cleaned component of every kept normal cluster, as one label map; the normals are
    smoothed first (`config.normal_smoothing`, scaled by the longer side / reference_side).

    Returns:
        [H, W] int32: 0..K-1 the component of each pixel, NO_PLANE elsewhere.
    """
    h, w = valid.shape
    min_pixels = min_plane_pixels(h, w, config)
    sigma = config.normal_smoothing * max(h, w) / config.reference_side
    clusters, _ = cluster_normals(smooth_normals(normals, valid, sigma), valid, config, seed=seed)
    out = np.full((h, w), NO_PLANE, dtype=np.int32)
    next_id = 0
    for cluster in range(int(clusters.max()) + 1):
        for component in clean_components(clusters == cluster, config, min_pixels):
            out[component] = next_id
            next_id += 1
    return out


def min_plane_pixels(height: int, width: int, config: NormalClusterConfig) -> int:
    """The smallest component or plane kept, in pixels."""
    return max(1, int(np.ceil(config.min_plane_fraction * height * width)))


def cut_by_instances(
    components: np.ndarray, instances: np.ndarray, *, min_pixels: int, max_planes: int
) -> np.ndarray:
    """Planes = (normal component) x (instance mask) intersections.

    Instances are painted from the smallest to the largest, so where masks overlap the larger
    one wins (as in the released code); intersections and then the planes left after painting
    smaller than `min_pixels` are dropped, and the `max_planes` largest are kept.

    Args:
        components: [H, W] int, normal component per pixel or NO_PLANE.
        instances: [M, H, W] bool instance masks (may overlap).
    Returns:
        [H, W] int16 labels 0..P-1 by decreasing area, NO_PLANE elsewhere.
    """
    h, w = components.shape
    if instances.ndim != 3 or instances.shape[1:] != (h, w):
        raise ValueError(f"instances must be [M, {h}, {w}], got {instances.shape}")
    n_comp = int(components.max()) + 1 if components.size else 0
    painted = np.full((h, w), NO_PLANE, dtype=np.int64)
    if n_comp == 0:
        return painted.astype(np.int16)
    areas = instances.reshape(len(instances), -1).sum(axis=1)
    next_label = 0
    for m in np.argsort(areas, kind="stable"):
        inside = instances[m] & (components >= 0)
        ids = components[inside]
        counts = np.bincount(ids, minlength=n_comp)
        big = counts >= min_pixels
        if not big.any():
            continue
        lut = np.full(n_comp, NO_PLANE, dtype=np.int64)
        lut[big] = next_label + np.arange(int(big.sum()))
        next_label += int(big.sum())
        new = lut[ids]
        target = painted[inside]
        target[new >= 0] = new[new >= 0]
        painted[inside] = target
    return relabel_by_area(painted, min_pixels=min_pixels, max_planes=max_planes)


def relabel_by_area(labels: np.ndarray, *, min_pixels: int, max_planes: int) -> np.ndarray:
    """Labels renumbered 0..P-1 by decreasing area, dropping those below `min_pixels` and beyond
    the `max_planes` largest. [H, W] int in, [H, W] int16 out."""
    out = np.full(labels.shape, NO_PLANE, dtype=np.int16)
    valid = labels >= 0
    if not valid.any():
        return out
    counts = np.bincount(labels[valid])
    order = [int(i) for i in np.argsort(-counts, kind="stable") if counts[i] >= min_pixels][:max_planes]
    lut = np.full(len(counts), NO_PLANE, dtype=np.int16)
    lut[order] = np.arange(len(order), dtype=np.int16)
    out[valid] = lut[labels[valid]]
    return out


def mean_normals(labels: np.ndarray, normals: np.ndarray, count: int) -> np.ndarray:
    """[count, 3] unit mean of `normals` [H, W, 3] over each label 0..count-1 of `labels`."""
    valid = labels >= 0
    sums = np.zeros((count, 3))
    np.add.at(sums, labels[valid].astype(np.int64), np.nan_to_num(normals[valid]).astype(np.float64))
    return sums / np.maximum(np.linalg.norm(sums, axis=1, keepdims=True), 1e-12)


def plane_masks(
    normals: np.ndarray, instances: np.ndarray, config: NormalClusterConfig, *, seed: int
) -> PlaneMasks:
    """The plane masks of one view.

    Args:
        normals: [H, W, 3] unit normals (camera frame; NaN or zero where unknown).
        instances: [M, H, W] bool instance masks of the view's image.
        config: clustering and cleaning settings.
        seed: seeds the k-means.
    Returns:
        PlaneMasks with at most `config.max_planes` planes.
    """
    h, w = normals.shape[:2]
    valid = valid_normals(normals)
    components = normal_components(normals, valid, config, seed=seed)
    labels = cut_by_instances(
        components, instances, min_pixels=min_plane_pixels(h, w, config), max_planes=config.max_planes
    )
    count = int(labels.max()) + 1 if (labels >= 0).any() else 0
    areas = np.bincount(labels[labels >= 0].astype(np.int64), minlength=count)
    return PlaneMasks(labels=labels, normals=mean_normals(labels, normals, count), areas=areas)
