from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from scipy.spatial.transform import Rotation

from g4splat.poses.config import SceneFrameConfig
from g4splat.poses.up_and_scale import (
    ScaleSource,
    SceneFrame,
    UpSource,
    estimate_scene_frame,
    mean_camera_up,
    scale_threshold,
)


def angle_degrees(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def room(seed: int, *, floor: bool = True, pitch_degrees: float = 25.0):
    """A 5 x 4 x 2.6 m room in a random world frame: (cameras, points, true up, rotation).

    Cameras at 1.5 m look towards one corner pitched down by `pitch_degrees`; points lie on the
    floor (when `floor`), the walls and on clutter.
    """
    rng = np.random.default_rng(seed)
    parts = [
        np.c_[rng.uniform(0, 5, 1500), np.zeros(1500), rng.uniform(0, 2.6, 1500)],
        np.c_[rng.uniform(0, 5, 1500), np.full(1500, 4.0), rng.uniform(0, 2.6, 1500)],
        np.c_[np.zeros(1200), rng.uniform(0, 4, 1200), rng.uniform(0, 2.6, 1200)],
        rng.uniform([0.5, 0.5, 0.0], [4.5, 3.5, 1.5], (600, 3)),
    ]
    if floor:
        parts.append(np.c_[rng.uniform(0, 5, (2500, 2)), rng.normal(0, 0.005, 2500)])
    points = np.concatenate(parts) + rng.normal(0, 0.003, (sum(len(p) for p in parts), 3))
    K = intrinsics_from_fov(320, 240, 70.0)
    cams = []
    for i in range(12):
        eye = np.array([1.0 + 3.0 * i / 11, 1.2 + 1.6 * rng.uniform(), 1.5])
        yaw = rng.uniform(0, np.pi / 2)  # a capture facing one corner: the pitch does not average out
        direction = np.array([np.cos(yaw), np.sin(yaw), -np.tan(np.radians(pitch_degrees))])
        cams.append(Camera(K, 320, 240, look_at(eye, eye + direction, [0, 0, 1]), name=f"{i}.png"))
    rotation = Rotation.random(random_state=seed).as_matrix()
    moved = []
    for cam in cams:
        T = cam.world_to_camera.copy()
        T[:3, :3] = T[:3, :3] @ rotation.T
        moved.append(cam.with_pose(T))
    return moved, points @ rotation.T, rotation @ [0.0, 0.0, 1.0], rotation


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_up_comes_from_floor_and_walls_not_the_tilted_camera_up(seed):
    cams, points, up, _ = room(seed)
    assert angle_degrees(mean_camera_up(cams), up) > 15, "handheld cameras pitch: their up is off"
    frame = estimate_scene_frame(cams, points, SceneFrameConfig(), seed=seed)
    assert frame.up_source is UpSource.PLANES and frame.planes == 4
    assert angle_degrees(frame.up, up) < 1.0
    assert frame.plane_fraction > 0.8


def test_walls_alone_give_up_and_a_cloud_without_planes_falls_back_to_the_cameras():
    cams, points, up, rotation = room(3, floor=False)
    walls = estimate_scene_frame(cams, points, SceneFrameConfig(), seed=0)
    assert walls.up_source is UpSource.PLANES and angle_degrees(walls.up, up) < 1.0
    blob = np.random.default_rng(0).normal(0, 1, (3000, 3)) + rotation @ [2.5, 2.0, 1.0]
    fallback = estimate_scene_frame(cams, blob, SceneFrameConfig(), seed=0)
    assert fallback.up_source is UpSource.CAMERA_UP
    np.testing.assert_allclose(fallback.up, mean_camera_up(cams))


def test_rows_of_wallpaper_features_do_not_tilt_the_up_direction():
    """Periodic wallpaper puts features in horizontal rows; a tilted plane through rows on two
    walls collects more of them than a sparsely textured floor holds."""
    rng = np.random.default_rng(7)
    height = rng.choice(np.arange(0.1, 2.6, 0.15), 12000)
    along = rng.uniform(0, 1, 12000)
    wall = rng.integers(0, 4, 12000)
    corners = np.array([[0, 0], [5, 0], [5, 4], [0, 4], [0, 0]], dtype=float)
    xy = corners[wall] + along[:, None] * (corners[wall + 1] - corners[wall])
    floor = np.c_[rng.uniform(0, 5, (300, 2)), np.zeros(300)]
    points = np.concatenate([np.c_[xy, height], floor]) + rng.normal(0, 0.003, (12300, 3))
    cams, _, up, rotation = room(8)
    frame = estimate_scene_frame(cams, points @ rotation.T, SceneFrameConfig(), seed=0)
    assert frame.up_source is UpSource.PLANES and angle_degrees(frame.up, up) < 1.0


def test_scale_follows_the_scene_units_and_metric_scenes_keep_metres():
    cams, points, _, _ = room(4)
    config = SceneFrameConfig(typical_depth_m=2.0)
    metric = estimate_scene_frame(cams, points, config, metadata={"scale": "metres"})
    assert metric.scale_source is ScaleSource.METRIC and metric.units_per_metre == 1.0 and metric.metric
    assert scale_threshold(0.05, metric) == pytest.approx(0.05)
    unscaled = estimate_scene_frame(cams, points, config)
    assert unscaled.scale_source is ScaleSource.MEDIAN_DEPTH
    assert 0.5 < unscaled.units_per_metre < 2.0, "a room seen from 1-3 m away is about metric"
    assert unscaled.median_depth == pytest.approx(2.0 * unscaled.units_per_metre)

    shrink = 0.125
    small = [c.with_pose(np.block([[c.R, shrink * c.t[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])) for c in cams]
    scaled = estimate_scene_frame(small, points * shrink, config)
    assert scaled.units_per_metre == pytest.approx(unscaled.units_per_metre * shrink, rel=1e-6)
    assert scale_threshold(0.1, scaled) == pytest.approx(0.1 * shrink * unscaled.units_per_metre)
    assert scaled.camera_extent == pytest.approx(unscaled.camera_extent * shrink)


def test_scene_metadata_up_wins_and_the_frame_round_trips(tmp_path):
    cams, points, _, _ = room(5)
    frame = estimate_scene_frame(cams, points, SceneFrameConfig(), metadata={"scale": "metres", "up": [0, 0, 2]})
    assert frame.up_source is UpSource.SCENE_METADATA
    np.testing.assert_allclose(frame.up, [0, 0, 1])
    frame.save(tmp_path)
    back = SceneFrame.load(tmp_path)
    np.testing.assert_allclose(back.up, frame.up)
    assert back.to_json() == frame.to_json()
    with pytest.raises(FileNotFoundError):
        SceneFrame.load(tmp_path / "elsewhere")
