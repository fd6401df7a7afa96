"""Alignment of depth / disparity estimates to sparse points: the robust fit, visibility, ranges."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.depth_init.align import (
    PointsInView,
    align_estimate,
    depth_range,
    fit_scale_shift,
    points_in_view,
)
from g4splat.depth_init.backend import DepthEstimate, DepthKind
from g4splat.depth_init.config import AlignmentConfig

CONFIG = AlignmentConfig()


def test_fit_recovers_scale_and_shift_despite_noise_and_outliers():
    rng = np.random.default_rng(0)
    depth = rng.uniform(1.0, 6.0, 400)
    true_scale, true_shift = 2.5, -0.3
    # The estimate is affine in inverse depth: x = (1/depth - shift) / scale, with 1% noise.
    x = (1.0 / depth - true_shift) / true_scale * (1.0 + 0.01 * rng.standard_normal(400))
    outliers = rng.choice(400, 80, replace=False)
    x[outliers] = rng.uniform(x.min(), x.max(), 80)
    fit = fit_scale_shift(x, 1.0 / depth, CONFIG)
    assert fit.scale == pytest.approx(true_scale, rel=0.02)
    assert fit.shift == pytest.approx(true_shift, abs=0.02)
    assert fit.points == 400
    assert 300 <= fit.inliers <= 330, "the 80 outliers (less the few that land near the truth) are rejected"
    # 1% noise on x is up to 2.8% on 1 / depth here (the shift is negative); the median is below 2%.
    assert fit.median_relative_error < 0.02


def test_fit_survives_outliers_that_drag_plain_least_squares_off():
    rng = np.random.default_rng(0)
    depth = rng.uniform(1.0, 6.0, 400)
    x = 1.0 / depth
    x[:80] = 5.0 * x[:80]
    A = np.stack([x, np.ones_like(x)], axis=1) * depth[:, None]
    (plain_scale, _), *_ = np.linalg.lstsq(A, np.ones_like(x), rcond=None)
    assert abs(plain_scale - 1.0) > 0.1
    robust = fit_scale_shift(x, 1.0 / depth, CONFIG)
    assert robust.scale == pytest.approx(1.0, rel=1e-6) and robust.shift == pytest.approx(0.0, abs=1e-6)
    assert robust.inliers == 320


def test_fit_refuses_too_few_points_and_constant_estimates():
    with pytest.raises(ValueError, match="usable points"):
        fit_scale_shift(np.arange(1.0, 4.0), np.arange(1.0, 4.0), CONFIG)
    with pytest.raises(ValueError, match="constant"):
        fit_scale_shift(np.ones(20), np.linspace(0.2, 1.0, 20), CONFIG)


def _camera(width: int = 40, height: int = 30) -> Camera:
    K = intrinsics_from_fov(width, height, 60.0)
    w2c = look_at(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0]))
    return Camera(K, width, height, w2c, "a.png")


def test_points_in_view_keeps_front_inside_and_unoccluded_points():
    cam = _camera()
    ray = cam.unproject_depth(np.ones((30, 40)))[15, 20]
    points = np.array(
        [
            2.0 * ray,  # visible
            4.0 * ray,  # hidden behind the first, same pixel
            -2.0 * ray,  # behind the camera
            [100.0, 0.0, 1.0],  # outside the image
        ]
    )
    seen = points_in_view(points, cam, CONFIG)
    assert seen.ids.tolist() == [0]
    assert seen.depth == pytest.approx([2.0])
    assert seen.uv[0] == pytest.approx([20.0, 15.0])
    # Observations from SfM replace the occlusion test.
    observed = points_in_view(points, cam, CONFIG, observed=np.array([1, 2]))
    assert observed.ids.tolist() == [1]


def test_align_disparity_estimate_gives_metric_depth_and_marks_far_pixels_invalid():
    rng = np.random.default_rng(1)
    true_depth = 2.0 + np.linspace(0.0, 2.0, 40)[None, :] * np.ones((30, 1))
    disparity = 3.0 / true_depth + 0.5  # affine in inverse depth
    disparity[0, 0] = np.nan
    disparity[29, 39] = 3.0 / 100.0 + 0.5  # 100 m: beyond 20 x the median point depth
    estimate = DepthEstimate(disparity, DepthKind.DISPARITY, np.ones((30, 40)))
    uv = np.stack([rng.integers(0, 40, 60), rng.integers(0, 30, 60)], axis=1).astype(np.float64)
    points = PointsInView(uv=uv, depth=true_depth[uv[:, 1].astype(int), uv[:, 0].astype(int)], ids=np.arange(60))
    aligned = align_estimate(estimate, points, CONFIG)
    assert aligned.fit is not None and aligned.fit.inliers == 60
    assert np.isnan(aligned.depth[0, 0]) and aligned.confidence[0, 0] == 0.0
    assert np.isnan(aligned.depth[29, 39])
    finite = np.isfinite(aligned.depth)
    assert finite.sum() == 30 * 40 - 2
    np.testing.assert_allclose(aligned.depth[finite], true_depth[finite], rtol=1e-5)

    too_few = PointsInView(uv=uv[:3], depth=points.depth[:3], ids=np.arange(3))
    unaligned = align_estimate(estimate, too_few, CONFIG)
    assert unaligned.fit is None and np.isnan(unaligned.depth).all()
    metric = DepthEstimate(true_depth, DepthKind.DEPTH, np.ones((30, 40)))
    assert align_estimate(metric, too_few, CONFIG).depth == pytest.approx(true_depth), "metric depth is kept as is"


def test_depth_range_widens_percentiles():
    points = PointsInView(uv=np.zeros((101, 2)), depth=np.linspace(1.0, 3.0, 101), ids=np.arange(101))
    near, far = depth_range(points, (0.0, 100.0), 0.25)
    assert near == pytest.approx(0.75) and far == pytest.approx(3.75)
    assert depth_range(PointsInView(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64)), (2.0, 98.0), 0.3) is None
