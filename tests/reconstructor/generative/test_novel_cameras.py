"""Plane-aware and elliptical novel cameras in an analytic room (floor z = 0, wall x = 2)."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov

from g4splat.generative.config import CameraObjective, GenerativeConfig
from g4splat.generative.novel_cameras import (
    PlaneTarget,
    camera_up,
    elliptical_cameras,
    horizontal_basis,
    plane_cameras,
    score_positions,
)
from g4splat.generative.visibility_grid import VisibilityGrid

W, H, FOV = 64, 48, 90.0
UP = np.array([0.0, 0.0, 1.0])


def _room_grid() -> VisibilityGrid:
    """[-2, 2]^2 x [0, 2.5] free space visible, a 0.25 margin around it unseen."""
    size = 0.125
    origin = np.array([-2.25, -2.25, -0.25])
    shape = (36, 36, 24)
    blank = VisibilityGrid(origin=origin, voxel_size=size, visible=np.zeros(shape, dtype=bool))
    c = blank.centres()
    inside = (np.abs(c[:, 0]) < 2.0) & (np.abs(c[:, 1]) < 2.0) & (c[:, 2] > 0.0) & (c[:, 2] < 2.5)
    return VisibilityGrid(origin=origin, voxel_size=size, visible=inside.reshape(shape))


def _targets() -> tuple[PlaneTarget, PlaneTarget]:
    g = np.linspace(-1.9, 1.9, 40)
    fx, fy = np.meshgrid(g, g)
    floor = np.stack([fx.ravel(), fy.ravel(), np.zeros(fx.size)], axis=1)
    wy, wz = np.meshgrid(np.linspace(-1.9, 1.9, 30), np.linspace(0.1, 2.4, 20))
    wall = np.stack([np.full(wy.size, 2.0), wy.ravel(), wz.ravel()], axis=1)
    return (
        PlaneTarget(0, np.array([0.0, 0.0, 1.0]), 0.0, floor.mean(axis=0), floor),
        PlaneTarget(1, np.array([-1.0, 0.0, 0.0]), -2.0, wall.mean(axis=0), wall),
    )


def _share_seen(camera: Camera, points: np.ndarray) -> float:
    uv, z = camera.project(points)
    inside = (z > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] < W - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < H - 0.5)
    return float(inside.mean())


def _forward(camera: Camera) -> np.ndarray:
    return camera.R[2]


def _plane_cameras(up=UP, objective=CameraObjective.PAPER, seed=0, max_planes=10):
    config = GenerativeConfig(position_candidates=512, camera_objective=objective, max_planes=max_planes)
    return plane_cameras(
        _targets(), _room_grid(), up, width=W, height=H, fov_degrees=FOV, config=config, scene_scale=6.0, seed=seed
    )


@pytest.mark.parametrize("objective", list(CameraObjective))
def test_wall_camera_sees_and_faces_the_wall(objective):
    grid = _room_grid()
    floor, wall = _targets()
    cams = _plane_cameras(objective=objective)
    assert [c.name for c in cams] == ["plane_0", "plane_1"]  # the floor has more points
    cam = cams[1]
    assert grid.lookup(cam.center[None])[0]
    assert abs(_forward(cam) @ wall.normal) > 0.8
    assert _share_seen(cam, wall.points) > 0.5
    to_centroid = wall.centroid - cam.center
    np.testing.assert_allclose(_forward(cam), to_centroid / np.linalg.norm(to_centroid), atol=1e-9)
    assert grid.lookup(cams[0].center[None])[0]


def test_paper_objective_prefers_seeing_most_of_the_wall():
    cam = _plane_cameras()[1]
    _, wall = _targets()
    assert _share_seen(cam, wall.points) > 0.8


def test_max_planes_keeps_the_largest():
    cams = _plane_cameras(max_planes=1)
    assert [c.name for c in cams] == ["plane_0"]


def test_up_sets_the_roll():
    for up in (UP, -UP):
        cam = _plane_cameras(up=up)[1]
        right, down = cam.R[0], cam.R[1]
        assert abs(right @ up) < 1e-9
        assert down @ up < 0
    a, b = _plane_cameras(up=UP)[1], _plane_cameras(up=-UP)[1]
    # Flipping up rolls the camera by 180 degrees about its view axis.
    np.testing.assert_allclose(a.center, b.center)
    np.testing.assert_allclose(b.R[:2], -a.R[:2], atol=1e-9)
    np.testing.assert_allclose(b.R[2], a.R[2], atol=1e-9)


def test_seeded_runs_are_identical():
    a, b = _plane_cameras(seed=3), _plane_cameras(seed=3)
    for ca, cb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ca.world_to_camera, cb.world_to_camera)


def test_looking_along_up_falls_back_to_another_axis():
    forward = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    ups = camera_up(forward, UP)
    np.testing.assert_array_equal(ups[1], UP)
    assert abs(ups[0] @ forward[0]) < 0.5
    # Only the voxel column straight above the floor's centroid is visible.
    floor, _ = _targets()
    visible = np.zeros((8, 8, 8), dtype=bool)
    visible[4, 4, 2:] = True
    grid = VisibilityGrid(origin=np.array([-2.0, -2.0, -0.5]), voxel_size=0.5, visible=visible)
    centred = PlaneTarget(0, floor.normal, 0.0, np.array([0.25, 0.25, 0.0]), floor.points)
    (cam,) = plane_cameras(
        [centred], grid, UP, width=W, height=H, fov_degrees=FOV, config=GenerativeConfig(), scene_scale=6.0, seed=0
    )
    np.testing.assert_allclose(cam.R @ cam.R.T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(_forward(cam), [0.0, 0.0, -1.0], atol=1e-9)


def test_paper_score_rewards_coverage_and_facing():
    _, wall = _targets()
    K = intrinsics_from_fov(W, H, FOV)
    positions = np.array([[-1.5, 0.0, 1.25], [1.0, 0.0, 1.25], [1.5, -1.9, 1.25], wall.centroid])
    s = score_positions(wall, positions, UP, K, W, H, CameraObjective.PAPER, scene_scale=6.0)
    assert s[0] > s[1]  # far enough to see the whole wall
    assert s[0] > s[2]  # head-on beats grazing
    assert s[3] == -np.inf
    r = score_positions(wall, positions, UP, K, W, H, CameraObjective.REFERENCE, scene_scale=6.0)
    assert r[0] > r[2] and r[3] == -np.inf


def test_elliptical_cameras_on_the_ellipse_looking_at_the_centre():
    centre = np.array([0.5, -0.2, 1.2])
    half = np.array([2.0, 1.0, 1.5])
    config = GenerativeConfig(ellipse_scale=0.5)
    cams = elliptical_cameras(centre, half, UP, count=12, width=W, height=H, fov_degrees=FOV, config=config)
    assert len(cams) == 12 and len({c.name for c in cams}) == 12
    for cam in cams:
        rel = cam.center - centre
        assert rel[2] == pytest.approx(0.0, abs=1e-9)
        assert (rel[0] / 1.0) ** 2 + (rel[1] / 0.5) ** 2 == pytest.approx(1.0)
        np.testing.assert_allclose(_forward(cam), -rel / np.linalg.norm(rel), atol=1e-9)
        assert abs(cam.R[0] @ UP) < 1e-9 and cam.R[1] @ UP < 0
    uv, _ = cams[0].project(centre[None])
    np.testing.assert_allclose(uv[0], [W / 2, H / 2], atol=1e-9)


def test_elliptical_cameras_respect_a_tilted_up():
    up = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    centre = np.zeros(3)
    half = np.array([1.0, 1.0, 1.0])
    cams = elliptical_cameras(
        centre, half, up, count=8, width=W, height=H, fov_degrees=FOV, config=GenerativeConfig(ellipse_scale=1.0)
    )
    e1, e2, _ = horizontal_basis(up)
    a, b = np.abs(e1) @ half, np.abs(e2) @ half
    for cam in cams:
        rel = cam.center - centre
        assert rel @ up == pytest.approx(0.0, abs=1e-9)
        assert (rel @ e1 / a) ** 2 + (rel @ e2 / b) ** 2 == pytest.approx(1.0)
        assert abs(cam.R[0] @ up) < 1e-9 and cam.R[1] @ up < 0
        np.testing.assert_allclose(_forward(cam), -rel / np.linalg.norm(rel), atol=1e-9)
