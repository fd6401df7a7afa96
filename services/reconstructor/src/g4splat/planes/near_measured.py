"""Chart interpolation that supervises: FILLED pixels close to measured depth on the same surface.

The chart's push-pull interpolation across a stereo hole is unreliable far from any match and
across depth edges (measured on the living room's view 0070: FILLED pixels within 4 px of the
measured back wall are a median 33 % off, the dresser and the side wall in front of it), but
within a colour-coherent region that is itself largely measured it bridges the gaps stereo
leaves in textureless or repetitive patches of one surface (views 0010, 0030, 0090: 2-4 %
off). A FILLED pixel becomes NEAR_MEASURED when it lies within `max_distance` pixels of a
measured (PLANE or CHART) pixel of its own fine superpixel, and that superpixel is measured
on at least `min_share` of its pixels and `min_pixels` pixels.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.ndimage import distance_transform_edt, find_objects

from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth

MEASURED_SOURCES = (DepthSource.PLANE, DepthSource.CHART)


def near_measured_mask(
    source: np.ndarray, regions: np.ndarray, *, max_distance: float, min_share: float, min_pixels: int
) -> np.ndarray:
    """[H, W] bool: the FILLED pixels that count as measured.

    Args:
        source: [H, W] uint8 DepthSource; regions: [H, W] int superpixel ids (>= 0).
        max_distance: pixels; the Euclidean distance to the nearest measured pixel of the
            same region.
        min_share, min_pixels: a region qualifies with at least this share and count of
            measured pixels.
    """
    measured = np.isin(source, MEASURED_SOURCES)
    filled = source == DepthSource.FILLED
    out = np.zeros(source.shape, dtype=bool)
    if not filled.any() or not measured.any():
        return out
    ids = regions.ravel()
    count = np.bincount(ids)
    measured_count = np.bincount(ids, weights=measured.ravel(), minlength=len(count))
    filled_count = np.bincount(ids, weights=filled.ravel(), minlength=len(count))
    qualifies = (measured_count >= np.maximum(min_pixels, min_share * count)) & (filled_count > 0)
    boxes = find_objects(regions + 1)
    for region in np.flatnonzero(qualifies):
        box = boxes[region]
        inside = regions[box] == region
        # The distance to the region's own measured pixels: a measured pixel across a colour
        # edge (another surface) must not count.
        distance = distance_transform_edt(~(inside & measured[box]))
        out[box] |= inside & filled[box] & (distance <= max_distance)
    return out


def with_near_measured(
    depth: PlaneAwareDepth, regions: np.ndarray, *, max_distance: float, min_share: float, min_pixels: int
) -> PlaneAwareDepth:
    """`depth` with the FILLED pixels of `near_measured_mask` relabelled NEAR_MEASURED (depth and
    normals unchanged: they are the chart's interpolation)."""
    take = near_measured_mask(
        depth.source, regions, max_distance=max_distance, min_share=min_share, min_pixels=min_pixels
    )
    if not take.any():
        return depth
    source = depth.source.copy()
    source[take] = DepthSource.NEAR_MEASURED
    return replace(depth, source=source)
