from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at


@pytest.mark.parametrize("factor", [2, 3, 4])
def test_a_resized_camera_projects_onto_the_area_averaged_pixel(factor):
    rng = np.random.default_rng()
    K = intrinsics_from_fov(120, 96, 70.0)
    K[0, 2] += rng.uniform(-5, 5)
    K[1, 2] += rng.uniform(-5, 5)
    pose = look_at(rng.uniform(-1, 1, 3), np.array([0.0, 0.0, 5.0]), np.array([0.0, -1.0, 0.0]))
    big = Camera(K=K, world_to_camera=pose, width=120, height=96)
    small = big.resized(120 // factor, 96 // factor)
    points = big.unproject_depth(rng.uniform(2.0, 6.0, (96, 120)))
    # Pixel (i, j) of the small image averages the factor x factor block whose centre, in big
    # pixel coordinates, is factor * j + (factor - 1) / 2.
    j, i = 7, 5
    block = points[i * factor : (i + 1) * factor, j * factor : (j + 1) * factor].reshape(-1, 3)
    uv_big, _ = big.project(block)
    uv_small, _ = small.project(block)
    assert np.allclose(uv_big.mean(0), [factor * j + (factor - 1) / 2, factor * i + (factor - 1) / 2], atol=1e-6)
    assert np.allclose(uv_small.mean(0), [j, i], atol=1e-6)
