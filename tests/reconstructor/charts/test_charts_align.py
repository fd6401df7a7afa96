"""`align_charts`: deformed charts move to the sparse points and to each other, keeping shape."""

from __future__ import annotations

import numpy as np
import pytest
from charts_analytic import HEIGHT, WIDTH, wall_camera, wall_depth

from g4splat.charts.align_charts import align_charts, camera_extent, fill_depth_holes
from g4splat.charts.config import ChartsConfig


def test_fill_depth_holes_keeps_valid_pixels_and_fills_from_their_neighbourhood():
    depth = np.full((12, 16), 3.0, dtype=np.float32)
    depth[:, 8:] = 6.0
    holes = depth.copy()
    holes[2:5, 2:5] = np.nan
    holes[6:9, 11:14] = 0.0
    filled = fill_depth_holes(holes)
    valid = np.isfinite(holes) & (holes > 0)
    np.testing.assert_array_equal(filled[valid], holes[valid])
    assert filled[3, 3] == pytest.approx(3.0) and filled[7, 12] == pytest.approx(6.0)
    with pytest.raises(ValueError):
        fill_depth_holes(np.full((4, 4), np.nan))


def test_camera_extent_is_the_largest_distance_from_the_mean_centre():
    cams = [wall_camera(0.0), wall_camera(2.0)]
    assert camera_extent(cams, 1.1) == pytest.approx(1.1)


def _wall_points(cams, count: int, seed: int):
    """Per view: (uv, depth) of `count` random points of the true wall it sees."""
    rng = np.random.default_rng(seed)
    out = []
    for cam in cams:
        uv = np.stack([rng.uniform(1, WIDTH - 2, count), rng.uniform(1, HEIGHT - 2, count)], axis=1)
        out.append((uv, np.full(count, wall_depth(cam)[0, 0])))
    return out


def test_alignment_pulls_distorted_charts_onto_the_sparse_points_and_keeps_their_shape():
    cams = [wall_camera(0.0), wall_camera(0.6)]
    truth = np.stack([wall_depth(c) for c in cams])
    u = np.linspace(-1.0, 1.0, WIDTH)[None, None, :]
    distorted = truth * (1.08 + 0.04 * u)  # a wrong scale and a tilt, as a poor alignment leaves
    distorted[0, 10:14, 10:14] = np.nan
    config = ChartsConfig(iterations=60, history_interval=20)
    result = align_charts(distorted.astype(np.float32), cams, _wall_points(cams, 40, 0), config, seed=0)

    before = np.abs(result.initial_depth - truth) / truth
    after = np.abs(result.depth - truth) / truth
    assert np.median(before) > 0.05
    assert np.median(after) < 0.25 * np.median(before)
    assert not result.measured[0, 10:14, 10:14].any() and result.measured[0, 0, 0]
    assert result.depth.shape == result.normals.shape[:3] == result.confidence.shape == (2, HEIGHT, WIDTH)
    assert (result.confidence >= 1.0).all()
    inner = result.normals[:, 1:-1, 1:-1]
    np.testing.assert_allclose(np.linalg.norm(inner, axis=-1), 1.0, atol=1e-4)
    assert np.abs(result.mean_curvature[:, 2:-2, 2:-2]).mean() < 0.1, "a plane 3 m away stays nearly flat"
    assert [h.iteration for h in result.history] == [20, 40, 60]
    assert result.history[-1].fit < result.history[0].fit


def test_alignment_is_reproducible_with_a_seed():
    cams = [wall_camera(0.0), wall_camera(0.6)]
    depth = (np.stack([wall_depth(c) for c in cams]) * 1.05).astype(np.float32)
    config = ChartsConfig(iterations=5)
    points = _wall_points(cams, 10, 1)
    a = align_charts(depth, cams, points, config, seed=3)
    b = align_charts(depth, cams, points, config, seed=3)
    np.testing.assert_array_equal(a.depth, b.depth)
    with pytest.raises(ValueError):
        align_charts(depth[:1], cams, points, config)
