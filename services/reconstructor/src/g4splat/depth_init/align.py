"""Alignment of a depth or disparity estimate to the sparse points a view sees.

A relative estimate is affine in inverse depth (Ranftl et al., MiDaS, TPAMI 2022), so the fit
is aligned_disparity = scale * x + shift with x the estimate in disparity space, by weighted
least squares whose residuals are relative (divided by the point's disparity, i.e. relative
depth errors to first order), made robust by a few trimmed rounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.depth_init.backend import DepthEstimate, DepthKind
from g4splat.depth_init.config import AlignmentConfig


@dataclass(frozen=True)
class PointsInView:
    """The sparse points one view sees.

    Attributes:
        uv: [M, 2] pixel coordinates (OpenCV: pixel centres at integers).
        depth: [M] camera z-depth, > 0.
        ids: [M] indices into the point set that was projected.
    """

    uv: np.ndarray
    depth: np.ndarray
    ids: np.ndarray

    def __len__(self) -> int:
        return len(self.depth)


@dataclass(frozen=True)
class ScaleShift:
    """aligned_disparity = scale * disparity + shift, fitted on `inliers` of `points` points."""

    scale: float
    shift: float
    points: int
    inliers: int
    median_relative_error: float


@dataclass(frozen=True)
class AlignedDepth:
    """An estimate turned into z-depth.

    Attributes:
        depth: [H, W] float32 z-depth in the points' units; NaN where invalid.
        confidence: [H, W] float32, the estimate's, 0 where depth is NaN.
        fit: the disparity fit, None when too few points (then `depth` is NaN everywhere for a
            disparity estimate, and the estimate itself for a depth estimate).
    """

    depth: np.ndarray
    confidence: np.ndarray
    fit: ScaleShift | None


def points_in_view(
    xyz: np.ndarray,
    camera: Camera,
    config: AlignmentConfig,
    observed: np.ndarray | None = None,
) -> PointsInView:
    """The points of `xyz` the view sees: in front, inside the image, and not occluded.

    With `observed` (the ids of the points SfM matched in this image) only those are kept and
    no occlusion test is needed. Otherwise occlusion is tested among the points themselves: in
    each `zbuffer_cell` x `zbuffer_cell` pixel cell, points farther than (1 + zbuffer_tolerance)
    x the nearest point of the cell are hidden.

    Args:
        xyz: [N, 3] world points.
        camera: the view.
        config: `zbuffer_cell`, `zbuffer_tolerance`.
        observed: optional [K] indices into `xyz`.
    Returns:
        `PointsInView` (ids index `xyz`).
    """
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    ids = np.arange(len(xyz)) if observed is None else np.asarray(observed, dtype=np.int64)
    uv, z = camera.project(xyz[ids])
    inside = (z > 0) & np.all(np.isfinite(uv), axis=1)
    inside &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5)
    inside &= (uv[:, 1] >= -0.5) & (uv[:, 1] <= camera.height - 0.5)
    uv, z, ids = uv[inside], z[inside], ids[inside]
    if observed is None and len(z):
        cell = config.zbuffer_cell
        cols = int(np.ceil(camera.width / cell)) + 1
        row = np.floor((uv[:, 1] + 0.5) / cell).astype(np.int64)
        key = row * cols + np.floor((uv[:, 0] + 0.5) / cell).astype(np.int64)
        nearest = np.full(key.max() + 1, np.inf)
        np.minimum.at(nearest, key, z)
        visible = z <= nearest[key] * (1.0 + config.zbuffer_tolerance)
        uv, z, ids = uv[visible], z[visible], ids[visible]
    return PointsInView(uv=uv, depth=z, ids=ids)


def sample_nearest(values: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """[M] values of an [H, W] map at the pixels nearest to uv [M, 2] (clamped to the image)."""
    h, w = values.shape
    col = np.clip(np.round(uv[:, 0]).astype(np.int64), 0, w - 1)
    row = np.clip(np.round(uv[:, 1]).astype(np.int64), 0, h - 1)
    return values[row, col]


def fit_scale_shift(
    disparity: np.ndarray,
    target_disparity: np.ndarray,
    config: AlignmentConfig,
    weights: np.ndarray | None = None,
) -> ScaleShift:
    """Robust (scale, shift) with scale * disparity + shift ~ target_disparity.

    The start is the Theil-Sen line (median of pairwise slopes; robust to 29% outliers, where
    plain least squares can be dragged to a flat line). Each round then keeps the
    (1 - trim_fraction) share of points with the smallest relative residual and solves the
    weighted least squares on them, with residuals relative to the target; the last fit uses
    the inliers (relative error <= inlier_threshold) when there are enough of them.

    Args:
        disparity: [M] estimate in disparity space.
        target_disparity: [M] 1 / point depth, > 0.
        config: iterations, trim_fraction, inlier_threshold, min_points.
        weights: optional [M] >= 0 (e.g. the estimate's confidence).
    Returns:
        the fit.
    Raises:
        ValueError: fewer than `min_points` finite pairs, or a degenerate (constant) estimate.
    """
    x = np.asarray(disparity, dtype=np.float64)
    y = np.asarray(target_disparity, dtype=np.float64)
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    usable = np.isfinite(x) & np.isfinite(y) & (y > 0) & (w > 0)
    x, y, w = x[usable], y[usable], w[usable]
    if len(x) < config.min_points:
        raise ValueError(f"{len(x)} usable points, need {config.min_points}")
    if np.ptp(x) <= 1e-12 * max(1.0, np.abs(x).max()):
        raise ValueError("the estimate is constant at the points; scale and shift are undetermined")

    def solve(mask: np.ndarray) -> tuple[float, float]:
        sw = np.sqrt(w[mask]) / y[mask]
        A = np.stack([x[mask], np.ones(mask.sum())], axis=1) * sw[:, None]
        (s, b), *_ = np.linalg.lstsq(A, y[mask] * sw, rcond=None)
        return float(s), float(b)

    def relative(s: float, b: float) -> np.ndarray:
        return np.abs(s * x + b - y) / y

    keep_count = max(config.min_points, int(np.ceil((1.0 - config.trim_fraction) * len(x))))
    scale, shift = _theil_sen(x, y)
    for _ in range(config.iterations):
        order = np.argsort(relative(scale, shift))
        keep = np.zeros(len(x), dtype=bool)
        keep[order[:keep_count]] = True
        scale, shift = solve(keep)
    inliers = relative(scale, shift) <= config.inlier_threshold
    if inliers.sum() >= config.min_points:
        scale, shift = solve(inliers)
        inliers = relative(scale, shift) <= config.inlier_threshold
    depth_error = np.abs(y / np.maximum(scale * x + shift, 1e-12) - 1.0)
    return ScaleShift(
        scale=scale,
        shift=shift,
        points=len(x),
        inliers=int(inliers.sum()),
        median_relative_error=float(np.median(depth_error[inliers])) if inliers.any() else float("nan"),
    )


_THEIL_SEN_SAMPLES = 300
"""Theil-Sen looks at all pairs of at most this many points (evenly spread in x order)."""


def _theil_sen(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(slope, intercept): the median pairwise slope and the median residual intercept."""
    order = np.argsort(x)
    pick = order[np.unique(np.linspace(0, len(x) - 1, min(len(x), _THEIL_SEN_SAMPLES)).round().astype(int))]
    xs, ys = x[pick], y[pick]
    i, j = np.triu_indices(len(xs), k=1)
    dx = xs[j] - xs[i]
    apart = np.abs(dx) > 1e-12 * max(1.0, float(np.abs(xs).max()))
    slope = float(np.median((ys[j] - ys[i])[apart] / dx[apart]))
    return slope, float(np.median(y - slope * x))


def align_estimate(estimate: DepthEstimate, points: PointsInView, config: AlignmentConfig) -> AlignedDepth:
    """z-depth of `estimate` after fitting its disparity to `points`.

    Pixels become NaN where the estimate is invalid, where the aligned disparity is not
    positive, or where it is below `min_disparity_ratio` x the median point disparity.

    Args:
        estimate: [H, W] depth or disparity of the view.
        points: the sparse points the view sees.
        config: the fit settings.
    Returns:
        `AlignedDepth`; with too few usable points `fit` is None (see `AlignedDepth`).
    """
    disparity = estimate.disparity().astype(np.float64)
    valid = estimate.valid
    at_points = sample_nearest(np.where(valid, disparity, np.nan), points.uv) if len(points) else np.zeros(0)
    weights = sample_nearest(estimate.confidence, points.uv) if len(points) else np.zeros(0)
    try:
        fit = fit_scale_shift(at_points, 1.0 / points.depth, config, weights=weights)
    except ValueError:
        fit = None
    if fit is None:
        depth = estimate.values if estimate.kind is DepthKind.DEPTH else np.full(estimate.shape, np.nan)
        depth = np.where(valid, depth, np.nan).astype(np.float32)
        return AlignedDepth(depth=depth, confidence=np.where(np.isfinite(depth), estimate.confidence, 0.0), fit=None)
    aligned = fit.scale * disparity + fit.shift
    floor = config.min_disparity_ratio * float(np.median(1.0 / points.depth))
    ok = valid & np.isfinite(aligned) & (aligned > floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(ok, 1.0 / aligned, np.nan).astype(np.float32)
    confidence = np.where(ok, estimate.confidence, 0.0).astype(np.float32)
    return AlignedDepth(depth=depth, confidence=confidence, fit=fit)


def depth_range(points: PointsInView, percentiles: tuple[float, float], margin: float) -> tuple[float, float] | None:
    """(near, far) of a view: percentiles of its point depths widened by `margin`; None without points."""
    if len(points) == 0:
        return None
    lo, hi = np.percentile(points.depth, percentiles)
    near = float(lo) * (1.0 - margin)
    far = float(hi) * (1.0 + margin)
    if far <= near:
        far = near * (1.0 + 2.0 * margin) + 1e-6
    return near, far
