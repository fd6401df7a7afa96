"""Which scene points each local plane of a view holds: an occlusion-aware projection."""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.planes.global_planes import LocalPlane, PlaneRef
from g4splat.planes.ransac_fit import least_squares_plane

MAX_FIT_PIXELS = 20_000
"""A local plane's geometry is fitted to at most this many of its pixels (regular stride)."""


def associate_points(
    points: np.ndarray,
    camera: Camera,
    depth: np.ndarray,
    labels: np.ndarray,
    *,
    depth_tolerance: float,
) -> list[np.ndarray]:
    """The scene points lying on each local plane of one view.

    A point belongs to the pixel it projects to (nearest pixel centre) only if its z-depth is
    within `depth_tolerance` x the view's depth at that pixel, so points hidden behind the
    view's surface, or floating in front of it, are not counted.

    Args:
        points: [N, 3] world points (the scene cloud).
        camera: the view's camera; `depth` and `labels` are at its resolution.
        depth: [H, W] the view's z-depth (NaN or <= 0 unknown).
        labels: [H, W] int local plane per pixel, negative for none.
        depth_tolerance: relative depth tolerance (0.01 = 1%).
    Returns:
        One sorted array of unique int64 point indices per local plane 0..P-1, P = labels.max() + 1.
    """
    h, w = labels.shape
    if depth.shape != (h, w) or (camera.height, camera.width) != (h, w):
        raise ValueError(f"depth {depth.shape}, labels {labels.shape} and camera {camera.height}x{camera.width} differ")
    count = int(labels.max()) + 1 if labels.size and labels.max() >= 0 else 0
    if count == 0 or len(points) == 0:
        return [np.zeros(0, dtype=np.int64) for _ in range(count)]
    uv, z = camera.project(points)
    front = np.isfinite(uv).all(axis=1) & (z > 0)
    u = np.full(len(points), -1, dtype=np.int64)
    v = np.full(len(points), -1, dtype=np.int64)
    u[front] = np.round(uv[front, 0]).astype(np.int64)
    v[front] = np.round(uv[front, 1]).astype(np.int64)
    inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    idx = np.nonzero(inside)[0]
    pixel_depth = depth[v[idx], u[idx]]
    label = labels[v[idx], u[idx]].astype(np.int64)
    with np.errstate(invalid="ignore"):
        on_surface = (label >= 0) & (pixel_depth > 0) & (np.abs(z[idx] - pixel_depth) <= depth_tolerance * pixel_depth)
    idx, label = idx[on_surface], label[on_surface]
    order = np.argsort(label, kind="stable")
    idx, label = idx[order], label[order]
    bounds = np.searchsorted(label, np.arange(count + 1))
    return [np.unique(idx[bounds[i] : bounds[i + 1]]) for i in range(count)]


def view_local_planes(
    view: str,
    camera: Camera,
    depth: np.ndarray,
    labels: np.ndarray,
    points: np.ndarray,
    *,
    depth_tolerance: float,
) -> list[LocalPlane]:
    """The local planes of one view, ready to merge.

    Each plane's geometry is the least-squares plane of its own pixels lifted with `depth`,
    its normal facing the camera; its point set comes from `associate_points`. Planes with
    fewer than 3 pixels of valid depth are left out.

    Args:
        view: the view's image name.
        camera, depth, labels, depth_tolerance: as in `associate_points`.
        points: [N, 3] the scene cloud.
    """
    ids = associate_points(points, camera, depth, labels, depth_tolerance=depth_tolerance)
    lifted = camera.unproject_depth(np.nan_to_num(depth.astype(np.float64), nan=0.0))
    ok = np.isfinite(depth) & (depth > 0)
    out = []
    for local_id, point_ids in enumerate(ids):
        pixels = lifted[(labels == local_id) & ok]
        if len(pixels) < 3:
            continue
        pixels = pixels[:: max(1, len(pixels) // MAX_FIT_PIXELS)]
        plane = least_squares_plane(pixels)
        plane = plane.oriented(camera.center - plane.centroid)
        out.append(LocalPlane(ref=PlaneRef(view, local_id), point_ids=point_ids, plane=plane))
    return out
