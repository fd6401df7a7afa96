from __future__ import annotations

import numpy as np
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.render.views import TrainView
from g4splat.train.dense_init import supervision_points

W, H = 40, 30


def _wall_view(rng: np.random.Generator, eye: np.ndarray, flip_normals: bool) -> TrainView:
    """A view of the plane z = 3 (normal -z, facing cameras at z < 3) with its exact depth."""
    pose = look_at(eye, np.array([0.0, 0.0, 3.0]), np.array([0.0, -1.0, 0.0]))
    cam = Camera(K=intrinsics_from_fov(W, H, 60.0), world_to_camera=pose, width=W, height=H)
    origin, dirs = cam.pixel_rays()
    t = (3.0 - origin[2]) / dirs[..., 2]
    depth = t  # z-depth, since the rays have camera z = 1
    normal_cam = cam.R @ np.array([0.0, 0.0, -1.0])
    normals = np.broadcast_to(normal_cam * (-1.0 if flip_normals else 1.0), (H, W, 3)).copy()
    depth[rng.random((H, W)) < 0.2] = np.nan
    image = torch.from_numpy(rng.random((H, W, 3)).astype(np.float32))
    return TrainView(
        camera=cam,
        image=image,
        depth=torch.from_numpy(depth.astype(np.float32)),
        normals=torch.from_numpy(normals.astype(np.float32)),
    )


def test_points_lie_on_the_supervised_surface_and_face_the_cameras():
    rng = np.random.default_rng()
    views = [_wall_view(rng, np.array([x, 0.2, 0.0]), flip_normals=(x > 0)) for x in (-0.5, 0.5)]
    seeds = supervision_points(views, count=800, seed=int(rng.integers(1 << 30)))
    supervised = sum(int(torch.isfinite(v.depth).sum()) for v in views)
    assert 600 < len(seeds) < 1000 < supervised
    assert np.allclose(seeds.xyz[:, 2], 3.0, atol=1e-4)
    assert np.allclose(seeds.normals, [0.0, 0.0, -1.0], atol=1e-5)
    assert np.all((seeds.rgb >= 0) & (seeds.rgb <= 1))


def test_every_pixel_is_used_below_the_count_and_unsupervised_views_give_nothing():
    rng = np.random.default_rng()
    view = _wall_view(rng, np.array([0.0, 0.0, 0.0]), flip_normals=False)
    seeds = supervision_points([view], count=10**6, seed=0)
    assert len(seeds) == int(torch.isfinite(view.depth).sum())
    bare = TrainView(camera=view.camera, image=view.image)
    assert len(supervision_points([bare], count=100, seed=0)) == 0


def test_pixels_without_a_usable_normal_seed_nothing():
    rng = np.random.default_rng()
    view = _wall_view(rng, np.array([0.0, 0.0, 0.0]), flip_normals=False)
    normals = view.normals.clone()
    normals[:, : W // 2] = 0.0
    normals[0, W - 1] = float("nan")
    seeds = supervision_points([TrainView(view.camera, view.image, view.depth, normals)], count=10**6, seed=0)
    usable = torch.isfinite(view.depth)
    usable[:, : W // 2] = False
    usable[0, W - 1] = False
    assert len(seeds) == int(usable.sum())
    assert np.all(np.isfinite(seeds.normals))


def test_views_the_sparse_points_miss_are_found_and_their_seeds_add_up():
    from g4splat.train.dense_init import views_without_points

    rng = np.random.default_rng(0)
    seen = _wall_view(rng, np.array([0.0, 0.0, 0.0]), flip_normals=False)
    away = TrainView(
        camera=Camera(
            K=seen.camera.K,
            world_to_camera=look_at(np.zeros(3), np.array([0.0, 0.0, -3.0]), np.array([0.0, -1.0, 0.0])),
            width=W,
            height=H,
        ),
        image=seen.image,
    )
    points = np.column_stack([rng.uniform(-0.5, 0.5, 50), rng.uniform(-0.5, 0.5, 50), np.full(50, 3.0)])
    assert views_without_points([seen, away], points, 30) == [away]
    assert views_without_points([seen, away], points, 51) == [seen, away]
    assert views_without_points([seen], np.zeros((0, 3)), 1) == [seen]
    a = supervision_points([seen], count=100, seed=0)
    both = a + supervision_points([seen], count=50, seed=1)
    assert len(both) == len(a) + len(supervision_points([seen], count=50, seed=1))
    assert np.array_equal(both.xyz[: len(a)], a.xyz)
