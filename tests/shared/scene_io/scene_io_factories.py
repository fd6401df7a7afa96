"""Random cameras and sparse models for the scene I/O tests (imported by the test modules)."""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera, CameraModel, Distortion, quaternion_to_rotation
from g4splat_shared.scene_io.colmap import SparsePoints


def assert_same_camera(a: Camera, b: Camera, tol: float = 1e-9) -> None:
    assert a.name == b.name
    assert (a.width, a.height) == (b.width, b.height)
    np.testing.assert_allclose(a.K, b.K, atol=tol, rtol=0)
    np.testing.assert_allclose(a.world_to_camera, b.world_to_camera, atol=tol, rtol=0)
    da = (a.distortion or Distortion()).coefficients()
    db = (b.distortion or Distortion()).coefficients()
    np.testing.assert_allclose(da, db, atol=tol, rtol=0)


def random_pose(rng: np.random.Generator) -> np.ndarray:
    """[4, 4] world-to-camera with a uniformly random rotation."""
    T = np.eye(4)
    T[:3, :3] = quaternion_to_rotation(rng.normal(size=4))
    T[:3, 3] = rng.uniform(-5.0, 5.0, size=3)
    return T


def random_distortion(rng: np.random.Generator, model: CameraModel) -> Distortion | None:
    k = rng.uniform(-0.2, 0.2, size=5)
    p = rng.uniform(-0.01, 0.01, size=2)
    return {
        CameraModel.SIMPLE_PINHOLE: None,
        CameraModel.PINHOLE: None,
        CameraModel.SIMPLE_RADIAL: Distortion(k1=k[0]),
        CameraModel.RADIAL: Distortion(k1=k[0], k2=k[1]),
        CameraModel.OPENCV: Distortion(k1=k[0], k2=k[1], p1=p[0], p2=p[1]),
        CameraModel.FULL_OPENCV: Distortion(k1=k[0], k2=k[1], p1=p[0], p2=p[1], k3=k[2]),
    }[model]


def random_camera(rng: np.random.Generator, model: CameraModel, name: str) -> Camera:
    """A camera that `model` is the simplest COLMAP model for."""
    width, height = int(rng.integers(200, 2000)), int(rng.integers(200, 2000))
    fx = rng.uniform(0.5, 2.0) * width
    square = model in (CameraModel.SIMPLE_PINHOLE, CameraModel.SIMPLE_RADIAL, CameraModel.RADIAL)
    fy = fx if square else fx * rng.uniform(0.9, 1.1)
    K = np.array(
        [
            [fx, 0.0, width / 2 + rng.uniform(-20, 20)],
            [0.0, fy, height / 2 + rng.uniform(-20, 20)],
            [0.0, 0.0, 1.0],
        ]
    )
    return Camera(K=K, width=width, height=height, world_to_camera=random_pose(rng), name=name,
                  distortion=random_distortion(rng, model))


def random_sparse_model(
    rng: np.random.Generator, cameras: list[Camera], num_points: int = 40
) -> tuple[SparsePoints, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Random points (non-contiguous ids) and random observations of them in every camera."""
    ids = rng.choice(100_000, size=num_points, replace=False).astype(np.int64)
    points = SparsePoints(
        xyz=rng.normal(size=(num_points, 3)) * 3.0,
        rgb=rng.integers(0, 256, size=(num_points, 3)),
        error=rng.uniform(0.0, 2.0, size=num_points),
        ids=ids,
    )
    observations, keypoints = {}, {}
    for cam in cameras:
        seen = rng.choice(ids, size=int(rng.integers(0, num_points)), replace=False)
        observations[cam.name] = seen
        keypoints[cam.name] = rng.uniform(0, [cam.width, cam.height], size=(len(seen), 2))
    return points, observations, keypoints

