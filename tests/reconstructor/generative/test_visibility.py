"""Visibility grid and visibility masks on analytic scenes (a box room seen from inside)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.generative.config import GenerativeConfig
from g4splat.generative.visibility_grid import (
    VisibilityGrid,
    build_visibility_grid,
    grid_shape,
    scene_bounds,
)
from g4splat.generative.visibility_mask import alpha_mask, ray_sample_count, visibility_mask

W, H = 64, 48
UP = np.array([0.0, 0.0, 1.0])


def _camera(eye, target, fov: float) -> Camera:
    return Camera(K=intrinsics_from_fov(W, H, fov), width=W, height=H, world_to_camera=look_at(eye, target, UP))


def _box_depth(camera: Camera, half: float = 1.0) -> np.ndarray:
    """[H, W] exact z-depth of the inside of the box [-half, half]^3 seen from a camera inside it."""
    origin, dirs = camera.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        exits = (np.sign(dirs) * half - origin) / dirs
    exits[~np.isfinite(exits) | (exits <= 0)] = np.inf
    return exits.min(axis=-1)


def _seen_reference(grid: VisibilityGrid, depths, cameras) -> np.ndarray:
    """Slow twin of build_visibility_grid: numpy projection, one view at a time."""
    centres = grid.centres()
    seen = np.zeros(len(centres), dtype=bool)
    for depth, cam in zip(depths, cameras, strict=True):
        uv, z = cam.project(centres)
        front = z > 0
        u = np.round(np.where(front, uv[:, 0], -1)).astype(int)
        v = np.round(np.where(front, uv[:, 1], -1)).astype(int)
        inside = front & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        surface = np.zeros(len(centres))
        surface[inside] = depth[v[inside], u[inside]]
        ok = np.isfinite(surface) & (surface > 0)
        seen |= inside & ok & (z <= surface)
    return seen.reshape(grid.shape)


def _mask_reference(grid: VisibilityGrid, camera: Camera, depth, alpha, config: GenerativeConfig) -> np.ndarray:
    """Slow twin of visibility_mask: one pixel at a time through VisibilityGrid.lookup."""
    q = ray_sample_count(grid, camera, depth)
    fractions = (np.arange(q - config.drop_last_samples) + 0.5) / q
    origin, dirs = camera.pixel_rays()
    out = np.zeros(depth.shape, dtype=bool)
    for v in range(camera.height):
        for u in range(camera.width):
            d = depth[v, u]
            if not (np.isfinite(d) and d > 0 and alpha[v, u] > config.alpha_threshold):
                continue
            points = origin + fractions[:, None] * d * dirs[v, u]
            out[v, u] = bool(grid.lookup(points).all())
    return out


@pytest.fixture(scope="module")
def room():
    """Training views of the box [-1, 1]^3 that all look towards -x, away from the wall x = +1.

    `wide` sees the whole -x half of the room; `corner` sits near the +x wall (so the grid's
    bounds reach it) with a narrow cone along -x, so the +x side stays unseen.
    """
    wide = _camera([0.2, 0.0, 0.0], [-1.0, 0.0, 0.0], 120.0)
    corner = _camera([0.95, 0.85, 0.85], [-1.0, 0.85, 0.85], 30.0)
    cameras = [wide, corner]
    depths = [_box_depth(c) for c in cameras]
    config = GenerativeConfig(grid_resolution=32)
    grid = build_visibility_grid(depths, cameras, config)
    return cameras, depths, config, grid


def test_grid_matches_slow_twin_and_marks_free_space(room):
    cameras, depths, config, grid = room
    assert max(grid.shape) == 32
    np.testing.assert_array_equal(grid.visible, _seen_reference(grid, depths, cameras))
    probes = np.array([[-0.5, 0.0, 0.0], [-0.9, 0.3, -0.3], [0.6, 0.0, 0.0], [0.9, -0.5, 0.0], [-1.2, 0.0, 0.0]])
    np.testing.assert_array_equal(grid.lookup(probes), [True, True, False, False, False])


def test_bounds_cover_observed_points_with_margin(room):
    cameras, depths, _, _ = room
    lo, hi = scene_bounds(depths, cameras, margin=0.1)
    assert np.all(lo < -1.0) and np.all(hi[1:] > 1.0)
    assert hi[0] > 0.95
    lo0, hi0 = scene_bounds(depths, cameras, margin=0.0)
    np.testing.assert_allclose(lo0, [-1.0, -1.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(hi - hi0, 0.1 * (hi0 - lo0))


def test_novel_view_of_unseen_wall_is_unseen(room):
    _, _, config, grid = room
    # The grid reaches the wall, so its voxels are unseen, not merely outside.
    assert grid.origin[0] + grid.shape[0] * grid.voxel_size > 1.0
    novel = _camera([-0.6, 0.0, 0.0], [1.0, 0.0, 0.0], 60.0)
    depth = _box_depth(novel)
    alpha = np.ones((H, W))
    seen = visibility_mask(grid, novel, depth, alpha, config)
    assert seen.shape == (H, W) and seen.dtype == bool
    assert not seen.any()
    np.testing.assert_array_equal(seen, _mask_reference(grid, novel, depth, alpha, config))


def test_novel_view_of_observed_wall_is_seen(room):
    _, _, config, grid = room
    novel = _camera([-0.2, 0.1, 0.0], [-1.0, 0.0, 0.1], 60.0)
    depth = _box_depth(novel)
    alpha = np.ones((H, W))
    seen = visibility_mask(grid, novel, depth, alpha, config, chunk_elements=4096)
    assert seen.all()
    np.testing.assert_array_equal(seen, _mask_reference(grid, novel, depth, alpha, config))


def test_view_across_the_room_splits_seen_and_unseen(room):
    _, _, config, grid = room
    # Looks along +y from inside the wide view's frustum: the left of the image (towards -x)
    # is observed, the right (+x) is not.
    novel = _camera([-0.5, -0.8, 0.0], [-0.5, 1.0, 0.0], 90.0)
    depth = _box_depth(novel)
    alpha = np.ones((H, W))
    seen = visibility_mask(grid, novel, depth, alpha, config)
    points = novel.unproject_depth(depth)
    observed = (points[..., 0] < -0.3) & (np.abs(points[..., 2]) < 0.5)
    assert observed.sum() > 100 and seen[observed].mean() > 0.95
    assert not seen[points[..., 0] > 0.5].any()
    np.testing.assert_array_equal(seen, _mask_reference(grid, novel, depth, alpha, config))


def test_low_alpha_and_invalid_depth_are_unseen(room):
    _, _, config, grid = room
    novel = _camera([-0.2, 0.1, 0.0], [-1.0, 0.0, 0.1], 60.0)
    depth = _box_depth(novel)
    alpha = np.ones((H, W))
    alpha[:, : W // 2] = config.alpha_threshold - 0.01
    depth[:5] = np.nan
    depth[5:8] = 0.0
    seen = visibility_mask(grid, novel, depth, alpha, config)
    assert not seen[:, : W // 2].any()
    assert not seen[:8].any()
    assert seen[8:, W // 2 :].all()
    np.testing.assert_array_equal(alpha_mask(alpha, config)[:, W // 2 :], True)
    assert not alpha_mask(alpha, config)[:, : W // 2].any()


def test_dropping_last_samples_keeps_surfaces_seen_only_from_the_front():
    # The room's free space seen from the front: a voxel is visible when its centre lies
    # inside the room. The voxels straddling the wall x = -1 have their centres behind it, so
    # the last samples of rays that end on the wall fall in unseen voxels.
    size = 0.1
    origin = np.full(3, -1.47)
    shape = (30, 30, 30)
    blank = VisibilityGrid(origin=origin, voxel_size=size, visible=np.zeros(shape, dtype=bool))
    inside = np.all(np.abs(blank.centres()) < 1.0, axis=1).reshape(shape)
    grid = VisibilityGrid(origin=origin, voxel_size=size, visible=inside)
    novel = _camera([-0.5, 0.0, 0.0], [-1.0, 0.0, 0.0], 120.0)
    depth = _box_depth(novel)
    alpha = np.ones((H, W))
    kept = visibility_mask(grid, novel, depth, alpha, GenerativeConfig(drop_last_samples=3))
    strict = visibility_mask(grid, novel, depth, alpha, GenerativeConfig(drop_last_samples=0))
    assert kept.all()
    assert not strict[H // 2, W // 2]
    reference = _mask_reference(grid, novel, depth, alpha, GenerativeConfig(drop_last_samples=0))
    np.testing.assert_array_equal(strict, reference)


def test_grid_shape_respects_voxel_cap():
    size, dims = grid_shape(np.array([4.0, 2.0, 1.0]), 64, 64**3)
    assert dims == (64, 32, 16) and size == pytest.approx(4.0 / 64)
    size, dims = grid_shape(np.array([1.0, 1.0, 1.0]), 64, 1000)
    assert np.prod(dims) <= 1000 and dims == (10, 10, 10)
    assert size == pytest.approx(0.1)


def test_save_load_round_trip(tmp_path, room):
    _, _, _, grid = room
    path = grid.save(tmp_path / "grid.npz")
    loaded = VisibilityGrid.load(path)
    np.testing.assert_array_equal(loaded.visible, grid.visible)
    np.testing.assert_allclose(loaded.origin, grid.origin)
    assert loaded.voxel_size == grid.voxel_size
    assert list(tmp_path.iterdir()) == [path]


def test_lookup_outside_and_non_finite_is_false():
    grid = VisibilityGrid(origin=np.zeros(3), voxel_size=0.5, visible=np.ones((2, 2, 2), dtype=bool))
    points = np.array([[0.1, 0.1, 0.1], [0.99, 0.99, 0.99], [1.01, 0.5, 0.5], [-0.01, 0.5, 0.5], [np.nan, 0, 0]])
    np.testing.assert_array_equal(grid.lookup(points), [True, True, False, False, False])
    assert grid.centres().shape == (8, 3)
    np.testing.assert_allclose(grid.centres()[0], [0.25, 0.25, 0.25])
    np.testing.assert_allclose(grid.centres()[1], [0.25, 0.25, 0.75])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu(room):
    cameras, depths, config, grid = room
    on_gpu = build_visibility_grid(depths, cameras, config, device="cuda")
    np.testing.assert_array_equal(on_gpu.visible, grid.visible)
    novel = _camera([0.0, -0.8, 0.0], [0.0, 1.0, 0.0], 90.0)
    depth = _box_depth(novel)
    alpha = np.ones((H, W))
    np.testing.assert_array_equal(
        visibility_mask(grid, novel, depth, alpha, config, device="cuda"),
        visibility_mask(grid, novel, depth, alpha, config),
    )
