"""Plane-aware depth of a view: ray/plane depth in plane masks, chart or aligned depth elsewhere.

G4Splat Sec. 3.1: inside each plane mask the depth is where the pixel's ray meets the fitted
global plane, which extends multi-view accuracy over the whole surface, including the parts
only one view sees. Visible non-plane pixels keep the chart depth; non-plane pixels no other
view sees take the initial depth aligned (scale and shift) to the plane depth.

Chart pixels whose initial depth was a hole (no stereo match) hold an interpolation with no
evidence behind it: they are marked FILLED, published for the consumers that need dense depth
(the visibility grid, pictures) and never supervise training, as in the `matcha` rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from g4splat.geometry.planes import plane_normals_camera, ray_plane_depth
from g4splat.planes.ransac_fit import Plane


class DepthSource(IntEnum):
    """Where each pixel of a plane-aware depth map came from (stored as uint8)."""

    INVALID = 0
    PLANE = 1
    CHART = 2
    INITIAL = 3
    FILLED = 4
    """Chart depth where the chart was interpolated, not measured: not supervision."""
    LAYOUT = 5
    """Single-view room structure (`g4splat.layout`) where nothing measured or plane-fitted is."""
    NEAR_MEASURED = 6
    """FILLED chart depth close to measured depth on the same surface (`planes.near_measured`):
    supervises."""


@dataclass(frozen=True)
class ScaleShift:
    """depth_out = scale x depth_in + shift."""

    scale: float
    shift: float

    def apply(self, depth: np.ndarray) -> np.ndarray:
        return self.scale * depth + self.shift


def fit_scale_shift(source: np.ndarray, target: np.ndarray) -> ScaleShift | None:
    """Least-squares scale and shift taking `source` [M] to `target` [M]; None when degenerate
    (fewer than 2 values, no spread, or a non-positive scale)."""
    s = np.asarray(source, dtype=np.float64)
    t = np.asarray(target, dtype=np.float64)
    if len(s) < 2 or np.ptp(s) <= 0:
        return None
    A = np.stack([s, np.ones_like(s)], axis=1)
    (scale, shift), *_ = np.linalg.lstsq(A, t, rcond=None)
    if not scale > 0:
        return None
    return ScaleShift(float(scale), float(shift))


@dataclass(frozen=True)
class PlaneAwareDepth:
    """One view's supervision for the structure loss.

    Attributes:
        depth: [H, W] float32 z-depth; NaN where invalid (never 0).
        normals: [H, W, 3] float32 camera-frame unit normals facing the camera; NaN where invalid.
        source: [H, W] uint8 DepthSource of each pixel.
        alignment: the scale/shift applied to the initial depth, None when none was used.
    """

    depth: np.ndarray
    normals: np.ndarray
    source: np.ndarray
    alignment: ScaleShift | None


def _valid(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


def plane_aware_depth(
    *,
    labels: np.ndarray,
    local_planes: dict[int, Plane],
    K: np.ndarray,
    world_to_camera: np.ndarray,
    chart_depth: np.ndarray,
    chart_normals: np.ndarray,
    initial_depth: np.ndarray | None,
    visible_views: np.ndarray,
    min_visible_views: int,
    min_ray_cosine: float,
    max_depth_ratio: float,
    min_alignment_pixels: int,
    initial_normals: np.ndarray | None = None,
    observed: np.ndarray | None = None,
) -> PlaneAwareDepth:
    """Compose a view's plane-aware depth.

    Args:
        labels: [H, W] int local plane per pixel (negative: none).
        local_planes: local id -> the fitted world plane of its global plane; labels without
            an entry (planes that could not be fitted) are treated as non-plane pixels.
        K, world_to_camera: the view's camera.
        chart_depth: [H, W] chart depth (NaN or <= 0 unknown); chart_normals: [H, W, 3].
        initial_depth: [H, W] initial (monocular / stereo) depth, or None.
        visible_views: [H, W] int how many views see each pixel's point, itself included.
        min_visible_views: non-plane pixels seen by fewer views count as unobserved.
        min_ray_cosine: grazing-ray limit of `ray_plane_depth`.
        max_depth_ratio: plane depths further than this factor from a valid chart depth are
            rejected (a wrong plane or a mask bleeding over an occluder).
        min_alignment_pixels: fewer valid plane pixels: the initial depth is aligned on the
            visible chart pixels instead.
        initial_normals: [H, W, 3] normals for the pixels filled from the initial depth; None
            uses the chart normals there.
        observed: [H, W] bool, False where the chart depth was interpolated; chart pixels there
            are FILLED. None: every chart pixel is measured.
    Returns:
        PlaneAwareDepth.
    """
    h, w = labels.shape
    measured = np.ones((h, w), dtype=bool) if observed is None else np.asarray(observed, dtype=bool)
    depth = np.full((h, w), np.nan, dtype=np.float32)
    normals = np.full((h, w, 3), np.nan, dtype=np.float32)
    source = np.full((h, w), DepthSource.INVALID, dtype=np.uint8)
    chart_ok = _valid(chart_depth)
    fitted_mask = np.zeros((h, w), dtype=bool)
    for local_id, plane in local_planes.items():
        mask = labels == local_id
        if not mask.any():
            continue
        fitted_mask |= mask
        z = ray_plane_depth(plane, K, world_to_camera, w, h, min_ray_cosine=min_ray_cosine)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = z / np.where(chart_ok, chart_depth, np.nan)
        off = chart_ok & ((ratio > max_depth_ratio) | (ratio < 1.0 / max_depth_ratio))
        take = mask & _valid(z) & ~off
        depth[take] = z[take]
        normals[take] = plane_normals_camera(plane, world_to_camera, K, w, h)[take]
        source[take] = DepthSource.PLANE
    seen = visible_views >= min_visible_views
    rest = source == DepthSource.INVALID
    chart_take = rest & chart_ok & (seen | fitted_mask | (initial_depth is None))
    depth[chart_take] = chart_depth[chart_take]
    normals[chart_take] = chart_normals[chart_take]
    source[chart_take] = DepthSource.CHART
    alignment = None
    unobserved = (source == DepthSource.INVALID) & ~fitted_mask
    if initial_depth is not None and unobserved.any():
        init_ok = _valid(initial_depth)
        on_plane = (source == DepthSource.PLANE) & init_ok
        if on_plane.sum() < min_alignment_pixels:
            on_plane = (source == DepthSource.CHART) & init_ok & measured
        alignment = fit_scale_shift(initial_depth[on_plane], depth[on_plane])
        fill_normals = chart_normals if initial_normals is None else initial_normals
        if alignment is not None:
            aligned = alignment.apply(initial_depth)
            take = unobserved & init_ok & (aligned > 0)
            depth[take] = aligned[take]
            normals[take] = fill_normals[take]
            source[take] = DepthSource.INITIAL
        rest = (source == DepthSource.INVALID) & chart_ok
        depth[rest] = chart_depth[rest]
        normals[rest] = chart_normals[rest]
        source[rest] = DepthSource.CHART
    source[(source == DepthSource.CHART) & ~measured] = DepthSource.FILLED
    return PlaneAwareDepth(depth=depth, normals=normals, source=source, alignment=alignment)
