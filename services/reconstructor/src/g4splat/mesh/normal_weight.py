"""Per-pixel |n . ray| weights for TSDF fusion, realised as repeated masked integrations.

Open3D's ScalableTSDFVolume (0.19) integrates an RGBD image with weight 1 on every voxel a valid
pixel updates and takes no per-pixel weight; a pixel valid in k of a view's passes therefore adds
weight k. Integrating the view once per quantised cosine level, each pass with the pixels at or
above that level, weights each pixel by its cosine rounded up to 1 / levels.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from g4splat.mesh.tsdf import DepthView


def ray_cosines(view: DepthView) -> np.ndarray:
    """[H, W] |n . ray| of each pixel's rendered normal and its unit viewing ray (0 without normal).

    Raises:
        ValueError: the view carries no normals.
    """
    if view.normals is None:
        raise ValueError(f"view {view.camera.name} has no normals")
    _, dirs = view.camera.pixel_rays()
    rays = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    return np.abs(np.sum(rays * view.normals, axis=-1))


def weight_counts(cosines: np.ndarray, levels: int, min_cosine: float) -> np.ndarray:
    """[H, W] int passes each pixel takes part in: ceil(cos * levels), at least 1, 0 below min_cosine."""
    counts = np.clip(np.ceil(cosines * levels), 1, levels).astype(np.int64)
    return np.where(cosines >= min_cosine, counts, 0)


def weighted_passes(views: Iterable[DepthView], levels: int, min_cosine: float) -> Iterator[DepthView]:
    """The masked copies of each view whose integration weights its pixels by |n . ray|.

    Args:
        views: depth maps with unit world normals.
        levels: quantisation of the cosine (1 = every pixel above `min_cosine` with weight 1).
        min_cosine: pixels seen more grazing than this are not fused.
    Yields:
        Up to `levels` views per input view, the k-th with depth only where the count >= k.
    """
    for view in views:
        counts = np.where(view.depth > 0, weight_counts(ray_cosines(view), levels, min_cosine), 0)
        for k in range(1, levels + 1):
            mask = counts >= k
            if not mask.any():
                break
            yield DepthView(
                camera=view.camera, depth=np.where(mask, view.depth, 0.0), rgb=view.rgb, normals=view.normals
            )
