"""Ray/plane depth on analytic planes, invalid intersections, and the plane-aware composition."""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera, look_at

from g4splat.geometry.planes import camera_rays, plane_normals_camera, ray_plane_depth
from g4splat.planes.plane_depth import DepthSource, fit_scale_shift, plane_aware_depth
from g4splat.planes.ransac_fit import Plane

# Off-centre principal point and non-square pixels, so a centred-K shortcut would fail.
K = np.array([[180.0, 0.0, 61.0], [0.0, 170.0, 35.5], [0.0, 0.0, 1.0]])
W, H = 96, 64


def plane(normal, point) -> Plane:
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    p = np.asarray(point, float)
    return Plane(normal=n, offset=float(n @ p), centroid=p)


def tilted_camera() -> Camera:
    return Camera(K, W, H, look_at(np.array([0.3, -0.4, 1.5]), np.array([2.5, 0.6, 1.0]), np.array([0.0, 0.0, 1.0])))


def test_ray_plane_depth_lands_on_the_plane_and_reprojects_to_its_pixel():
    cam = tilted_camera()
    wall = plane([-1.0, 0.2, 0.1], [3.0, 0.0, 1.0])
    z = ray_plane_depth(wall, cam.K, cam.world_to_camera, W, H, min_ray_cosine=0.05)
    assert z.shape == (H, W) and z.dtype == np.float32 and np.isfinite(z).all()
    points = cam.unproject_depth(z.astype(np.float64))
    assert np.abs(wall.distances(points.reshape(-1, 3))).max() < 1e-4
    uv, depth = cam.project(points.reshape(-1, 3))
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    np.testing.assert_allclose(uv, np.stack([u.ravel(), v.ravel()], 1), atol=1e-3)
    np.testing.assert_allclose(depth, z.ravel(), rtol=1e-5)


def test_fronto_parallel_plane_gives_constant_depth_with_any_principal_point():
    cam = Camera(K, W, H, np.eye(4))
    z = ray_plane_depth(plane([0, 0, -1], [0, 0, 2.5]), K, np.eye(4), W, H, min_ray_cosine=0.05)
    np.testing.assert_allclose(z, 2.5, rtol=1e-6)
    rays = camera_rays(cam.K, W, H)
    np.testing.assert_allclose(rays[35, 61], [0.0, -0.5 / 170.0, 1.0], atol=1e-12)  # at (cx, cy - 0.5)


def test_intersections_behind_the_camera_and_grazing_rays_are_nan_never_zero():
    # A floor 1 m below a camera that looks level: the upper half of the image never meets it.
    cam = Camera(K, W, H, look_at(np.zeros(3), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])))
    floor = plane([0, 0, 1], [0, 0, -1.0])
    z = ray_plane_depth(floor, cam.K, cam.world_to_camera, W, H, min_ray_cosine=0.05)
    rows_up = np.arange(H) < K[1, 2] - 1
    assert np.isnan(z[rows_up]).all()
    # Camera y is down = world -z: rays with y > 0 go down; they count unless grazing.
    rays = camera_rays(K, W, H)
    cosine = rays[..., 1] / np.linalg.norm(rays, axis=-1)
    np.testing.assert_array_equal(np.isfinite(z), cosine >= 0.05)
    assert np.isfinite(z[int(K[1, 2]) + 14 :]).all()
    assert not np.any(z == 0)
    # Near the horizon rays graze the floor: with a stricter limit more pixels become NaN.
    strict = ray_plane_depth(floor, cam.K, cam.world_to_camera, W, H, min_ray_cosine=0.3)
    assert np.isnan(strict).sum() > np.isnan(z).sum()
    assert np.all(np.isnan(strict) | (np.abs(strict - z) < 1e-4))


def test_plane_normals_face_the_camera():
    cam = tilted_camera()
    wall = plane([1.0, -0.2, -0.1], [3.0, 0.0, 1.0])  # normal pointing away from the camera
    n = plane_normals_camera(wall, cam.world_to_camera, cam.K, W, H)
    rays = camera_rays(cam.K, W, H)
    assert np.all((n * rays).sum(-1) < 0)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-6)


def test_fit_scale_shift_recovers_an_affine_map_and_refuses_degenerate_input():
    rng = np.random.default_rng(0)
    src = rng.uniform(1, 4, 500)
    fit = fit_scale_shift(src, 1.7 * src + 0.3)
    assert abs(fit.scale - 1.7) < 1e-9 and abs(fit.shift - 0.3) < 1e-9
    assert fit_scale_shift(np.ones(10), np.ones(10)) is None
    assert fit_scale_shift(src, -src) is None


def test_plane_aware_depth_combines_plane_chart_and_aligned_initial_depth():
    cam = Camera(K, W, H, np.eye(4))
    wall = plane([0.3, 0.1, -1], [0, 0, 3.0])
    labels = np.full((H, W), -1, np.int16)
    labels[:, : W // 2] = 0  # left half: the plane
    truth = ray_plane_depth(wall, K, np.eye(4), W, H, min_ray_cosine=0.05).astype(np.float64)
    chart = truth + np.random.default_rng(1).normal(0, 0.05, (H, W))  # noisy chart depth
    chart[:, -8:] = np.nan  # no chart depth at the right edge
    initial = (truth - 0.2) / 2.0  # wrong scale and shift
    visible = np.full((H, W), 2)
    visible[:, 3 * W // 4 :] = 1  # the right quarter only this view sees
    normals = np.zeros((H, W, 3), np.float32)
    normals[..., 2] = -1
    out = plane_aware_depth(
        labels=labels,
        local_planes={0: wall},
        K=cam.K,
        world_to_camera=cam.world_to_camera,
        chart_depth=chart,
        chart_normals=normals,
        initial_depth=initial,
        visible_views=visible,
        min_visible_views=2,
        min_ray_cosine=0.05,
        max_depth_ratio=3.0,
        min_alignment_pixels=10,
    )
    left, middle, right = out.source[:, : W // 2], out.source[:, W // 2 : 3 * W // 4], out.source[:, 3 * W // 4 :]
    assert np.all(left == DepthSource.PLANE) and np.all(middle == DepthSource.CHART)
    assert np.all(right == DepthSource.INITIAL)
    np.testing.assert_allclose(out.depth[:, : W // 2], truth[:, : W // 2], rtol=1e-6)
    np.testing.assert_allclose(out.depth[:, W // 2 : 3 * W // 4], chart[:, W // 2 : 3 * W // 4], rtol=1e-6)
    # The initial depth, aligned on the plane pixels, is metric again.
    np.testing.assert_allclose(out.depth[:, 3 * W // 4 :], truth[:, 3 * W // 4 :], rtol=1e-4)
    assert abs(out.alignment.scale - 2.0) < 1e-6 and abs(out.alignment.shift - 0.2) < 1e-6
    np.testing.assert_allclose(out.normals[:, : W // 2], np.broadcast_to(wall.normal, (H, W // 2, 3)), atol=1e-6)  # faces the camera already


def test_plane_aware_depth_marks_unreachable_plane_pixels_nan_without_chart_depth():
    # The camera looks level; the floor plane covers the whole mask but half of it is above
    # the horizon, where the ray never meets the floor and no chart depth exists.
    cam = Camera(K, W, H, look_at(np.zeros(3), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])))
    floor = plane([0, 0, 1], [0, 0, -1.0])
    labels = np.zeros((H, W), np.int16)
    chart = np.full((H, W), np.nan)
    out = plane_aware_depth(
        labels=labels,
        local_planes={0: floor},
        K=cam.K,
        world_to_camera=cam.world_to_camera,
        chart_depth=chart,
        chart_normals=np.full((H, W, 3), np.nan),
        initial_depth=None,
        visible_views=np.ones((H, W), int),
        min_visible_views=2,
        min_ray_cosine=0.05,
        max_depth_ratio=3.0,
        min_alignment_pixels=10,
    )
    top = np.arange(H) < K[1, 2] - 1
    assert np.isnan(out.depth[top]).all() and np.all(out.source[top] == DepthSource.INVALID)
    assert np.isnan(out.normals[top]).all()
    assert np.all(out.source[-10:] == DepthSource.PLANE) and not np.any(out.depth == 0)


def test_interpolated_chart_pixels_are_filled_but_planes_still_reach_them():
    cam = Camera(K, W, H, np.eye(4))
    wall = plane([0.3, 0.1, -1], [0, 0, 3.0])
    labels = np.full((H, W), -1, np.int16)
    labels[: H // 2] = 0  # top half: the plane
    truth = ray_plane_depth(wall, K, np.eye(4), W, H, min_ray_cosine=0.05).astype(np.float64)
    chart = 1.3 * truth  # an interpolation 30 % off ...
    observed = np.zeros((H, W), bool)
    observed[:, : W // 4] = True  # ... except on the left quarter, where stereo measured it
    chart[:, : W // 4] = truth[:, : W // 4]
    normals = np.zeros((H, W, 3), np.float32)
    normals[..., 2] = -1
    common = dict(
        labels=labels,
        local_planes={0: wall},
        K=cam.K,
        world_to_camera=cam.world_to_camera,
        chart_depth=chart,
        chart_normals=normals,
        initial_depth=None,
        visible_views=np.full((H, W), 2),
        min_visible_views=2,
        min_ray_cosine=0.05,
        max_depth_ratio=3.0,
        min_alignment_pixels=10,
    )
    out = plane_aware_depth(**common, observed=observed)
    top, bottom = out.source[: H // 2], out.source[H // 2 :]
    assert np.all(top == DepthSource.PLANE), "a plane extends over the pixels stereo did not measure"
    np.testing.assert_allclose(out.depth[: H // 2], truth[: H // 2], rtol=1e-6)
    assert np.all(bottom[:, : W // 4] == DepthSource.CHART) and np.all(bottom[:, W // 4 :] == DepthSource.FILLED)
    np.testing.assert_allclose(out.depth[H // 2 :], chart[H // 2 :], rtol=1e-6)  # still published, dense
    unmarked = plane_aware_depth(**common)
    assert not np.any(unmarked.source == DepthSource.FILLED)
