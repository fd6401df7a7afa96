"""The alternative surface extractions: normal-weighted TSDF and screened Poisson.

Scenes are analytic: the inside of a box room, or one wall, seen by pinhole cameras whose depth,
normals (facing the camera) and colours are exact.
"""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.mesh.config import MeshConfig, SurfaceMethod
from g4splat.mesh.extract import extract_mesh
from g4splat.mesh.normal_weight import ray_cosines, weight_counts, weighted_passes
from g4splat.mesh.poisson import OrientedPoints, oriented_points, poisson_surface
from g4splat.mesh.tsdf import DepthView, derive_tsdf_params, fuse_tsdf

ROOM_LO = np.array([-2.0, -1.5, 0.0])
ROOM_HI = np.array([2.0, 1.5, 2.5])
UP = np.array([0.0, 0.0, 1.0])


def colour_field(points: np.ndarray) -> np.ndarray:
    return np.clip((points - ROOM_LO) / (ROOM_HI - ROOM_LO), 0, 1)


def box_view(camera: Camera) -> DepthView:
    """Exact depth, inward normals and colours of the box room's inside seen from `camera`."""
    origin, dirs = camera.pixel_rays()
    with np.errstate(divide="ignore"):
        t_lo = (ROOM_LO - origin) / dirs
        t_hi = (ROOM_HI - origin) / dirs
    exits = np.where(np.isfinite(t_lo), np.maximum(t_lo, t_hi), np.inf)
    axis = exits.argmin(axis=-1)
    depth = exits.min(axis=-1).astype(np.float32)
    # The wall hit along `axis` faces back along the ray's component on that axis.
    component = np.take_along_axis(dirs, axis[..., None], axis=-1)[..., 0]
    normals = np.zeros(dirs.shape, dtype=np.float32)
    np.put_along_axis(normals, axis[..., None], -np.sign(component)[..., None], axis=-1)
    return DepthView(camera, depth, colour_field(camera.unproject_depth(depth)), normals)


def room_cameras(n: int = 6, width: int = 96, height: int = 72) -> list[Camera]:
    K = intrinsics_from_fov(width, height, 80.0)
    cams = []
    for i in range(n):
        angle = 2 * np.pi * i / n
        eye = np.array([0.4 * np.cos(angle), 0.3 * np.sin(angle), 1.3])
        target = eye + np.array([np.cos(angle), np.sin(angle), -0.15])
        cams.append(Camera(K, width, height, look_at(eye, target, UP), name=f"{i}.png"))
    return cams


def box_face_normals(points: np.ndarray) -> np.ndarray:
    """[N, 3] inward unit normal of the box face nearest each point."""
    gaps = np.concatenate([points - ROOM_LO, ROOM_HI - points], axis=1)
    face = gaps.argmin(axis=1)
    normals = np.zeros_like(points)
    normals[np.arange(len(points)), face % 3] = np.where(face < 3, 1.0, -1.0)
    return normals


def distance_to_box_surface(points: np.ndarray) -> np.ndarray:
    return np.minimum(points - ROOM_LO, ROOM_HI - points).min(axis=1)


def angle_to_face_degrees(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """[N] angle between each normal's line and its nearest face's normal (orientation ignored)."""
    cosine = np.abs(np.sum(normals * box_face_normals(points), axis=1))
    return np.degrees(np.arccos(np.clip(cosine, 0.0, 1.0)))


def away_from_edges(points: np.ndarray, margin: float) -> np.ndarray:
    """[N] bool: the point is near only one face (the normal of an edge or corner is ambiguous)."""
    gaps = np.sort(np.concatenate([points - ROOM_LO, ROOM_HI - points], axis=1), axis=1)
    return gaps[:, 1] > margin


def wall_view(eye: np.ndarray, target: np.ndarray, wall_x: float, size: int = 64) -> DepthView:
    """A camera at `eye` looking at `target`, seeing the plane x = wall_x (normal -x)."""
    K = intrinsics_from_fov(size, size, 60.0)
    camera = Camera(K, size, size, look_at(eye, target, UP), name="wall.png")
    origin, dirs = camera.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wall_x - origin[0]) / dirs[..., 0]
    depth = np.where(np.isfinite(t) & (t > 0), t, 0.0).astype(np.float32)
    normals = np.zeros((size, size, 3), np.float32)
    normals[..., 0] = np.where(depth > 0, -1.0, 0.0)
    return DepthView(camera, depth, np.full((size, size, 3), 0.5, np.float32), normals)


# --- normal weighting -------------------------------------------------------------------------


def test_weight_counts_round_the_cosine_up_and_drop_grazing_pixels():
    cosines = np.array([0.0, 0.05, 0.1, 0.26, 0.5, 0.51, 0.99, 1.0])
    counts = weight_counts(cosines, levels=4, min_cosine=0.1)
    np.testing.assert_array_equal(counts, [0, 0, 1, 2, 2, 3, 4, 4])
    assert np.all(np.diff(weight_counts(np.linspace(0, 1, 101), 8, 0.0)) >= 0)
    np.testing.assert_array_equal(weight_counts(cosines, levels=1, min_cosine=0.0), 1)


def test_weighted_passes_integrate_each_pixel_as_often_as_its_weight():
    view = box_view(room_cameras(n=1)[0])
    counts = weight_counts(ray_cosines(view), 4, 0.6)
    passes = list(weighted_passes([view], levels=4, min_cosine=0.6))
    assert 1 <= len(passes) <= 4
    times = np.sum([p.depth > 0 for p in passes], axis=0)
    np.testing.assert_array_equal(times, counts)
    # Every pass fuses the view's own depth, nothing else.
    for p in passes:
        kept = p.depth > 0
        np.testing.assert_array_equal(p.depth[kept], view.depth[kept])
    assert np.any(counts == 0) and np.any(counts == 4), "the box view has grazing and frontal pixels"


def test_ray_cosines_need_normals():
    view = box_view(room_cameras(n=1)[0])
    with pytest.raises(ValueError, match="no normals"):
        ray_cosines(DepthView(view.camera, view.depth, view.rgb))


def test_grazing_view_pulls_the_wall_less_when_weighted_by_the_ray_cosine():
    """A frontal view sees the wall at x=2, a grazing one (70 degrees) at x=2+bias: the fused
    wall lies between, nearer the frontal view's when samples are weighted by |n . ray|."""
    target = np.array([2.0, 0.0, 1.3])
    frontal = wall_view(np.array([0.5, 0.0, 1.3]), target, wall_x=2.0)
    slant = np.radians(70.0)
    eye = target + 1.5 * np.array([-np.cos(slant), np.sin(slant), 0.0])
    voxel = 0.01
    grazing = wall_view(eye, target, wall_x=2.0 + 2 * voxel)
    config = MeshConfig(voxel_size=voxel, sdf_trunc_voxels=8.0, depth_max=4.0, weight_levels=8, min_ray_cosine=0.0)
    params = derive_tsdf_params([frontal.depth], config)

    def wall_position(views: list[DepthView]) -> float:
        mesh = fuse_tsdf(views, params)
        near = (np.abs(mesh.vertices[:, 1]) < 0.1) & (np.abs(mesh.vertices[:, 2] - 1.3) < 0.1)
        assert near.sum() > 20
        return float(np.median(mesh.vertices[near, 0]))

    uniform = wall_position([frontal, grazing])
    weighted = wall_position(list(weighted_passes([frontal, grazing], 8, 0.0)))
    assert 2.0 < weighted < uniform < 2.0 + 2 * voxel
    assert uniform - weighted > 0.1 * voxel


def test_normal_weighted_tsdf_recovers_flat_walls():
    # Pixels finer than voxels: Open3D looks depth up at the nearest pixel, so a pixel footprint
    # wider than a voxel steps the fused surface on every slanted view (with or without weights).
    views = [box_view(c) for c in room_cameras(width=192, height=144)]
    config = MeshConfig(resolution=64, surface=SurfaceMethod.TSDF_NORMAL)
    result = extract_mesh(views, config)
    mesh, voxel = result.mesh, result.params.voxel_size
    assert result.summary()["surface"] == "tsdf_normal"
    assert mesh.num_triangles > 1000
    assert np.percentile(np.abs(distance_to_box_surface(mesh.vertices)), 95) < voxel
    flat = away_from_edges(mesh.vertices, 5 * voxel)
    assert np.percentile(angle_to_face_degrees(mesh.vertices[flat], mesh.normals[flat]), 90) < 5.0
    assert np.median(np.abs(mesh.colors - colour_field(mesh.vertices))) < 0.05


# --- Poisson -----------------------------------------------------------------------------------


def test_oriented_points_keep_pixels_with_depth_and_normal_within_range():
    view = box_view(room_cameras(n=1)[0])
    depth_max = float(np.percentile(view.depth, 50))
    samples = oriented_points([view], depth_max)
    assert len(samples.points) == int(np.sum(view.depth <= depth_max))
    np.testing.assert_allclose(np.linalg.norm(samples.normals, axis=1), 1.0, atol=1e-6)
    assert np.percentile(np.abs(distance_to_box_surface(samples.points)), 99) < 1e-4
    # The normals face the camera that saw the points.
    to_camera = view.camera.center - samples.points
    assert np.all(np.sum(samples.normals * to_camera, axis=1) > 0)
    with pytest.raises(ValueError, match="no oriented point"):
        oriented_points([view], depth_max=1e-3)


def test_poisson_recovers_flat_walls_with_colours():
    views = [box_view(c) for c in room_cameras()]
    config = MeshConfig(resolution=128, surface=SurfaceMethod.POISSON, poisson_depth=8)
    result = extract_mesh(views, config)
    mesh, voxel = result.mesh, result.params.voxel_size
    assert result.summary()["surface"] == "poisson"
    assert mesh.num_triangles > 1000
    distances = np.abs(distance_to_box_surface(mesh.vertices))
    assert np.percentile(distances, 90) < 2 * voxel
    flat = away_from_edges(mesh.vertices, 0.2) & (distances < 2 * voxel)
    assert flat.sum() > 0.3 * mesh.num_vertices
    assert np.percentile(angle_to_face_degrees(mesh.vertices[flat], mesh.normals[flat]), 90) < 5.0
    assert np.median(np.abs(mesh.colors[flat] - colour_field(mesh.vertices[flat]))) < 0.05
    # Cropped to the samples' bounding box grown by the truncation distance.
    samples = oriented_points(views, result.params.depth_max)
    assert np.all(mesh.vertices >= samples.points.min(axis=0) - result.params.sdf_trunc - 1e-9)
    assert np.all(mesh.vertices <= samples.points.max(axis=0) + result.params.sdf_trunc + 1e-9)


def _wall_and_blob(rng: np.random.Generator) -> tuple[OrientedPoints, np.ndarray]:
    """A dense 2 x 2 m wall in the plane z = 0 and a sparse 10 cm blob 1.5 m in front of it."""
    u, v = np.meshgrid(np.linspace(-1, 1, 161), np.linspace(-1, 1, 161))
    wall = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], axis=1)
    wall_normals = np.tile([0.0, 0.0, 1.0], (len(wall), 1))
    centre = np.array([0.6, 0.6, 1.5])
    directions = rng.normal(size=(40, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = np.concatenate([wall, centre + 0.05 * directions])
    normals = np.concatenate([wall_normals, directions])
    return OrientedPoints(points, normals, np.full_like(points, 0.5)), centre


def test_density_trimming_removes_the_sparse_far_blob_and_keeps_the_wall():
    samples, centre = _wall_and_blob(np.random.default_rng(0))

    def surface(quantile: float):
        return poisson_surface(samples, depth=7, density_quantile=quantile, point_voxel=0.0, crop_margin=0.05)

    untrimmed, trimmed = surface(0.0), surface(0.3)
    for mesh in (untrimmed, trimmed):
        on_wall = np.abs(mesh.vertices[:, 2]) < 0.03
        assert on_wall.sum() > 0.3 * mesh.num_vertices
    near_blob = [np.sum(np.linalg.norm(m.vertices - centre, axis=1) < 0.4) for m in (untrimmed, trimmed)]
    assert near_blob[0] > 0, "without trimming Poisson puts surface around the blob"
    assert near_blob[1] == 0
    # The trimmed wall is still flat: its normals lie along z.
    mesh = trimmed
    inner = (np.abs(mesh.vertices[:, :2]) < 0.8).all(axis=1) & (np.abs(mesh.vertices[:, 2]) < 0.03)
    angles = np.degrees(np.arccos(np.clip(np.abs(mesh.normals[inner, 2]), 0, 1)))
    assert inner.sum() > 100 and np.percentile(angles, 95) < 3.0


def test_surfaces_that_need_normals_refuse_views_without_them():
    views = [box_view(c) for c in room_cameras(n=2)]
    bare = [DepthView(v.camera, v.depth, v.rgb) for v in views]
    for method in (SurfaceMethod.TSDF_NORMAL, SurfaceMethod.POISSON):
        with pytest.raises(ValueError, match="no normals"):
            extract_mesh(bare, MeshConfig(resolution=64, surface=method))
    assert extract_mesh(bare, MeshConfig(resolution=64)).mesh.num_triangles > 0
