"""Visibility counts on two (and three) views of an analytic wall, with and without an occluder."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from charts_analytic import HEIGHT, WIDTH, wall_camera, wall_depth

from g4splat.charts.visibility import visibility_counts
from g4splat.geometry.projection import camera_tensors


def _inside_other(camera, other, depth) -> np.ndarray:
    """[H, W] True where camera's wall points project inside `other`'s image (numpy, independent)."""
    points = camera.unproject_depth(depth).reshape(-1, 3)
    uv, z = other.project(points)
    inside = (z > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= other.width - 0.5)
    inside &= (uv[:, 1] >= -0.5) & (uv[:, 1] <= other.height - 0.5)
    return inside.reshape(depth.shape)


def test_two_views_of_a_wall_see_exactly_their_overlap():
    cams = [wall_camera(0.0), wall_camera(1.0)]
    depths = np.stack([wall_depth(c) for c in cams])
    K, w2c = camera_tensors(cams, torch.float64)
    counts = visibility_counts(torch.from_numpy(depths), K, w2c).numpy()
    assert counts.dtype == np.int64 and counts.shape == (2, HEIGHT, WIDTH)
    for i, j in ((0, 1), (1, 0)):
        expected = _inside_other(cams[i], cams[j], depths[i])
        assert 0.3 < expected.mean() < 0.9, "the views overlap partly"
        np.testing.assert_array_equal(counts[i], expected.astype(np.int64))


def test_an_occluder_in_one_view_hides_what_lies_behind_it():
    cams = [wall_camera(0.0), wall_camera(1.0)]
    depths = np.stack([wall_depth(c) for c in cams])
    depths[1, 5:25, 0:20] = 1.0  # a box 1 m in front of the second camera
    K, w2c = camera_tensors(cams, torch.float64)
    counts = visibility_counts(torch.from_numpy(depths), K, w2c).numpy()
    points = cams[0].unproject_depth(depths[0]).reshape(-1, 3)
    uv, _ = cams[1].project(points)
    col, row = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    behind_box = ((row >= 5) & (row < 25) & (col >= 0) & (col < 20)).reshape(HEIGHT, WIDTH)
    overlap = _inside_other(cams[0], cams[1], depths[0])
    assert (behind_box & overlap).sum() > 50
    assert counts[0][behind_box].sum() == 0
    np.testing.assert_array_equal(counts[0][~behind_box], overlap[~behind_box].astype(np.int64))


def test_counts_add_up_over_views_and_unknown_depth_counts_nowhere():
    cams = [wall_camera(0.0), wall_camera(0.5), wall_camera(1.0), wall_camera(0.0, yaw_degrees=180.0)]
    depths = np.stack([wall_depth(c) for c in cams[:3]] + [np.full((HEIGHT, WIDTH), 2.0)])
    depths[1, :, :10] = np.nan
    K, w2c = camera_tensors(cams, torch.float64)
    counts = visibility_counts(torch.from_numpy(depths), K, w2c).numpy()
    assert (counts[1][:, :10] == 0).all()
    # View 0's pixels at the image centre are seen by views 1 and 2; the view looking away sees none.
    assert counts[0, HEIGHT // 2, WIDTH // 2 + 5] == 2
    assert counts.max() <= 3
    assert counts[3].sum() == 0
    alone = visibility_counts(torch.from_numpy(depths[:1]), K[:1], w2c[:1])
    assert alone.sum() == 0


def test_tolerance_is_relative_to_the_other_views_depth():
    cams = [wall_camera(0.0), wall_camera(0.2)]
    depths = np.stack([wall_depth(c) for c in cams])
    K, w2c = camera_tensors(cams, torch.float64)
    shifted = depths.copy()
    shifted[1] *= 1.05
    loose = visibility_counts(torch.from_numpy(shifted), K, w2c, relative_tolerance=0.1).numpy()
    strict = visibility_counts(torch.from_numpy(shifted), K, w2c, relative_tolerance=0.02).numpy()
    assert loose[0].sum() > 0.5 * loose[0].size and strict[0].sum() == 0
    with pytest.raises(ValueError):
        visibility_counts(torch.from_numpy(depths[0]), K, w2c)
