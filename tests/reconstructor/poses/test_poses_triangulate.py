from __future__ import annotations

import os

import numpy as np
import pytest

from fixtures import box_room as room
from g4splat.poses.config import TriangulationConfig
from g4splat.poses.triangulate import triangulate_known_poses
from g4splat.poses.views import PosedView


@pytest.fixture(scope="module")
def room_views(tmp_path_factory):
    folder = tmp_path_factory.mktemp("room")
    cams = room.cameras(5, width=480, height=360)
    room.write_images(folder / "images", cams)
    return [PosedView(camera=c, image_path=folder / "images" / c.name) for c in cams]


def test_points_from_known_poses_lie_on_the_true_surface(room_views, tmp_path):
    config = TriangulationConfig(num_threads=min(2, os.cpu_count() or 1))
    result = triangulate_known_poses(room_views, tmp_path / "colmap", config, seed=3)
    n = len(result.points)
    assert n > 300
    distance = room.distance_to_surface(result.points.xyz)
    assert np.median(distance) < 0.02
    assert np.percentile(distance, 90) < 0.06
    assert np.all(result.track_lengths >= 2)
    assert result.points.error.mean() < 1.0

    # Observations are keypoints (OpenCV pixel convention) that reproject onto their points.
    by_id = {int(i): k for k, i in enumerate(result.points.ids)}
    for view in room_views:
        ids = result.observations[view.name]
        assert len(ids) > 50
        uv, z = view.camera.project(result.points.xyz[[by_id[int(i)] for i in ids]])
        residual = np.linalg.norm(uv - result.keypoints[view.name], axis=1)
        assert np.median(residual) < 0.5 and np.all(z > 0)

    # Colours come from the images, not a constant.
    assert result.points.rgb.std(axis=0).min() > 10


def test_a_second_run_reuses_the_cached_model(room_views, tmp_path):
    config = TriangulationConfig(num_threads=1, max_image_size=320)
    first = triangulate_known_poses(room_views[:3], tmp_path, config, seed=1)
    database = tmp_path / "database.db"
    stamp = database.stat().st_mtime_ns
    again = triangulate_known_poses(room_views[:3], tmp_path, config, seed=1)
    assert database.stat().st_mtime_ns == stamp
    np.testing.assert_allclose(again.points.xyz, first.points.xyz)
    other = triangulate_known_poses(room_views[:2], tmp_path, config, seed=1)
    assert set(other.observations) == {room_views[0].name, room_views[1].name}


def test_bad_inputs_are_refused(room_views, tmp_path):
    from dataclasses import replace

    from g4splat_shared.camera import Distortion

    with pytest.raises(ValueError, match="at least two"):
        triangulate_known_poses(room_views[:1], tmp_path, TriangulationConfig())
    distorted = replace(room_views[1], camera=replace(room_views[1].camera, distortion=Distortion(k1=0.1)))
    with pytest.raises(ValueError, match="distortion"):
        triangulate_known_poses([room_views[0], distorted], tmp_path, TriangulationConfig())


def test_the_wide_baseline_retry_settings_triangulate_accurate_points(room_views, tmp_path):
    from g4splat.poses.config import WideBaselineConfig

    wide = WideBaselineConfig()
    config = TriangulationConfig(
        num_threads=1,
        max_image_size=320,
        max_num_features=wide.max_num_features,
        peak_threshold=wide.peak_threshold,
        min_num_inliers=wide.min_num_inliers,
        guided_matching=True,
    )
    plain = triangulate_known_poses(room_views[:3], tmp_path / "plain", TriangulationConfig(num_threads=1, max_image_size=320), seed=1)
    result = triangulate_known_poses(room_views[:3], tmp_path / "wide", config, seed=1)
    assert len(result.points) >= len(plain.points) > 50
    assert np.median(room.distance_to_surface(result.points.xyz)) < 0.02
