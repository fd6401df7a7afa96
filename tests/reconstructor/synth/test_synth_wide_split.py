"""The wide split: least mutually overlapping views, overlap measured on ground-truth depth."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.synth.wide_split import view_overlap, widest_views

W, H = 64, 48


def _camera(eye, target) -> Camera:
    return Camera(intrinsics_from_fov(W, H, 60.0), W, H, look_at(np.array(eye), np.array(target), np.array([0, 0, 1.0])))


def _wall_depth(camera: Camera, x: float) -> np.ndarray:
    """z-depth of the plane X = x seen by `camera` (0 where behind)."""
    origin, dirs = camera.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (x - origin[0]) / dirs[..., 0]
    return np.where(np.isfinite(z) & (z > 0), z, 0.0)


def test_overlap_is_one_with_itself_and_zero_facing_away():
    a = _camera([0, 0, 1.5], [3, 0, 1.5])
    away = _camera([0, 0, 1.5], [-3, 0, 1.5])
    beside = _camera([0, 0.5, 1.5], [3, 0.5, 1.5])
    depth_a = _wall_depth(a, 3.0)
    assert view_overlap(depth_a, a, depth_a, a, stride=4, tolerance=0.03) == 1.0
    assert view_overlap(depth_a, a, _wall_depth(away, -3.0), away, stride=4, tolerance=0.03) == 0.0
    shared = view_overlap(depth_a, a, _wall_depth(beside, 3.0), beside, stride=4, tolerance=0.03)
    assert 0.5 < shared < 1.0


def test_occluded_points_do_not_count_as_seen():
    a = _camera([0, 0, 1.5], [3, 0, 1.5])
    depth_a = _wall_depth(a, 3.0)
    # The same pose, but something stands 1 m in front of it: it sees none of a's wall.
    assert view_overlap(depth_a, a, np.full((H, W), 1.0), a, stride=4, tolerance=0.03) == 0.0


def test_widest_views_minimise_the_largest_pairwise_overlap():
    overlap = np.array(
        [
            [1.0, 0.9, 0.1, 0.2],
            [0.8, 1.0, 0.3, 0.1],
            [0.1, 0.2, 1.0, 0.6],
            [0.3, 0.1, 0.5, 1.0],
        ]
    )
    assert widest_views(overlap, 2) == (0, 2)
    assert widest_views(overlap, 3) == (0, 2, 3) or widest_views(overlap, 3) == (1, 2, 3)
    with pytest.raises(ValueError):
        widest_views(overlap[:1, :1], 2)
