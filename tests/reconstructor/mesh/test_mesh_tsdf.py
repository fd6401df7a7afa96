"""TSDF fusion of analytic depth maps of a box room seen from inside.

Keep this test: it is what catches the open3d 0.20 ScalableTSDFVolume regression (empty meshes).
"""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.mesh.clean import keep_large_components
from g4splat.mesh.config import MeshConfig
from g4splat.mesh.tsdf import DepthView, derive_tsdf_params, fuse_tsdf
from g4splat.mesh.types import TriangleMesh

ROOM_LO = np.array([-2.0, -1.5, 0.0])
ROOM_HI = np.array([2.0, 1.5, 2.5])


def box_interior_depth(camera: Camera) -> np.ndarray:
    """[H, W] z-depth of the inside of the axis-aligned room box, seen from `camera` inside it."""
    origin, dirs = camera.pixel_rays()
    with np.errstate(divide="ignore"):
        t_lo = (ROOM_LO - origin) / dirs
        t_hi = (ROOM_HI - origin) / dirs
    exit_t = np.where(np.isfinite(t_lo), np.maximum(t_lo, t_hi), np.inf).min(axis=-1)
    return exit_t.astype(np.float32)


def distance_to_box_surface(points: np.ndarray) -> np.ndarray:
    """[N] distance of points inside the box to its nearest face."""
    return np.minimum(points - ROOM_LO, ROOM_HI - points).min(axis=1)


def room_cameras(n: int = 6, width: int = 96, height: int = 72) -> list[Camera]:
    K = intrinsics_from_fov(width, height, 80.0)
    cams = []
    for i in range(n):
        angle = 2 * np.pi * i / n
        eye = np.array([0.4 * np.cos(angle), 0.3 * np.sin(angle), 1.3])
        target = eye + np.array([np.cos(angle), np.sin(angle), -0.15])
        cams.append(Camera(K, width, height, look_at(eye, target, np.array([0.0, 0.0, 1.0])), name=f"{i}.png"))
    return cams


def make_views(cameras: list[Camera]) -> list[DepthView]:
    views = []
    for cam in cameras:
        depth = box_interior_depth(cam)
        points = cam.unproject_depth(depth)
        rgb = np.clip((points - ROOM_LO) / (ROOM_HI - ROOM_LO), 0, 1)
        views.append(DepthView(camera=cam, depth=depth, rgb=rgb))
    return views


def test_fused_box_is_non_empty_and_lies_on_the_true_surface():
    views = make_views(room_cameras())
    params = derive_tsdf_params([v.depth for v in views], MeshConfig(resolution=128))
    mesh = fuse_tsdf(views, params)

    assert mesh.num_triangles > 1000, "ScalableTSDFVolume returned an (almost) empty mesh"
    distances = distance_to_box_surface(mesh.vertices)
    assert np.all(distances > -params.voxel_size)
    assert np.percentile(np.abs(distances), 95) < params.voxel_size
    # Vertex colours carry the analytic colour field (a function of position).
    expected = np.clip((mesh.vertices - ROOM_LO) / (ROOM_HI - ROOM_LO), 0, 1)
    assert np.median(np.abs(mesh.colors - expected)) < 0.05
    # The walls the cameras face are reconstructed over most of their visible height.
    wall_x = mesh.vertices[np.abs(mesh.vertices[:, 0] - ROOM_HI[0]) < params.voxel_size]
    assert np.ptp(wall_x[:, 2]) > 1.5


def test_derived_params_follow_the_depth_range_and_overrides():
    depth = np.linspace(0.5, 4.0, 100 * 80, dtype=np.float32).reshape(80, 100)
    depth[0, :10] = 0.0
    config = MeshConfig(resolution=200, sdf_trunc_voxels=4.0, depth_percentile=100.0, depth_margin=1.0)
    params = derive_tsdf_params([depth], config)
    assert params.depth_max == pytest.approx(4.0, rel=1e-6)
    assert params.voxel_size == pytest.approx(4.0 / 200)
    assert params.sdf_trunc == pytest.approx(4 * params.voxel_size)

    fixed = derive_tsdf_params([depth], config.model_copy(update={"voxel_size": 0.01, "depth_max": 2.0}))
    assert (fixed.voxel_size, fixed.depth_max) == (0.01, 2.0)
    with pytest.raises(ValueError, match="no valid depth"):
        derive_tsdf_params([np.zeros((4, 4))], config)


def test_depth_beyond_depth_max_is_not_fused():
    views = make_views(room_cameras(n=4))
    params = derive_tsdf_params([v.depth for v in views], MeshConfig(resolution=96, depth_max=2.0))
    mesh = fuse_tsdf(views, params)
    centers = np.stack([v.camera.center for v in views])
    nearest = np.linalg.norm(mesh.vertices[:, None, :] - centers[None], axis=-1).min(axis=1)
    assert mesh.num_triangles > 0
    # Points at z-depth <= 2 lie within 2 / cos(half diagonal fov) of a camera.
    assert nearest.max() < 2.0 / np.cos(np.radians(50.0)) + 2 * params.sdf_trunc


def _two_squares(gap: float, small_scale: float) -> TriangleMesh:
    def grid(n: int, scale: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
        u, v = np.meshgrid(np.linspace(0, scale, n), np.linspace(0, scale, n))
        verts = np.stack([u.ravel() + offset, v.ravel(), np.zeros(n * n)], axis=1)
        idx = np.arange(n * n).reshape(n, n)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
        return verts, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])

    v1, f1 = grid(21, 1.0, 0.0)
    v2, f2 = grid(4, small_scale, 1.0 + gap)
    verts = np.concatenate([v1, v2])
    tris = np.concatenate([f1, f2 + len(v1)])
    return TriangleMesh(verts, tris, np.full_like(verts, 0.5), np.tile([0.0, 0.0, 1.0], (len(verts), 1)))


def test_small_components_are_dropped_and_indices_renumbered():
    mesh = _two_squares(gap=0.5, small_scale=0.1)
    assert mesh.num_triangles == 800 + 18
    kept = keep_large_components(mesh, max_clusters=50, min_triangles=0, min_fraction=0.05)
    assert kept.num_triangles == 800 and kept.num_vertices == 441
    assert kept.vertices[:, 0].max() <= 1.0
    assert kept.triangles.max() == kept.num_vertices - 1

    both = keep_large_components(mesh, max_clusters=50, min_triangles=0, min_fraction=0.0)
    assert both.num_triangles == 818
    only_largest = keep_large_components(mesh, max_clusters=1, min_triangles=0, min_fraction=0.0)
    assert only_largest.num_triangles == 800
    by_count = keep_large_components(mesh, max_clusters=50, min_triangles=19, min_fraction=0.0)
    assert by_count.num_triangles == 800


def test_depth_view_selects_depth_masks_low_alpha_and_unmixes_background():
    from g4splat.mesh.config import FusedDepth
    from g4splat.mesh.extract import depth_view
    from g4splat.render.surfels import SurfelRender

    cam = room_cameras(n=1, width=4, height=2)[0]
    alpha = np.array([[1.0, 0.5, 0.2, 0.0], [1.0, 1.0, 1.0, 1.0]], dtype=np.float32)
    surface = np.array([0.2, 0.4, 0.6], dtype=np.float32)
    background = (1.0, 1.0, 1.0)
    rgb = alpha[..., None] * surface + (1 - alpha[..., None]) * np.asarray(background, dtype=np.float32)
    render = SurfelRender(
        rgb=rgb,
        alpha=alpha,
        depth_median=np.full((2, 4), 2.0, np.float32),
        depth_expected=np.full((2, 4), 3.0, np.float32),
        normals_world=np.tile(np.array([0.0, 0.0, -0.5], np.float32), (2, 4, 1)),
    )
    median = depth_view(render, cam, MeshConfig(min_alpha=0.4), background)
    np.testing.assert_array_equal(median.depth[0], [2.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(median.rgb[0, :3], np.tile(surface, (3, 1)), atol=1e-5)
    expected = depth_view(render, cam, MeshConfig(min_alpha=0.0, depth=FusedDepth.EXPECTED), background)
    np.testing.assert_array_equal(expected.depth[1], 3.0)
    # Normals are normalised where depth is kept and zero where it is blanked.
    np.testing.assert_allclose(median.normals[0, :2], [[0.0, 0.0, -1.0]] * 2)
    np.testing.assert_array_equal(median.normals[0, 2:], 0.0)
