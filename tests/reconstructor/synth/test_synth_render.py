from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.synth.geometry import box, concatenate, flipped, quad
from g4splat.synth.render import SceneRaycaster, Shading
from g4splat.synth.room import PointLight
from g4splat.synth.textures import Material, MaterialKind

_GREY = ((0.5, 0.5, 0.5),) * 3


def _wall_scene(shadows: bool = True, with_blocker: bool = False) -> SceneRaycaster:
    """A 10 m x 10 m plaster wall in the plane z = 3 facing -z, lit from (0, 0, 1)."""
    parts = [flipped(quad([-5, -5, 3], [10, 0, 0], [0, 10, 0], 0))]
    if with_blocker:
        parts.append(box((0.4, 0.4, 0.4), (0.0, 0.0, 2.0), 0))
    light = PointLight((0.0, 0.0, 1.0), 1.0, (1.0, 1.0, 1.0))
    materials = [Material(MaterialKind.PLASTER, _GREY, 0.5, 1)]
    return SceneRaycaster(concatenate(parts), materials, Shading((light,), 0.0, 1e9, shadows))


def _camera(width: int = 64, height: int = 48) -> Camera:
    K = intrinsics_from_fov(width, height, 60.0)
    K[0, 2] += 1.3
    pose = look_at(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0]))
    return Camera(K, width, height, pose, "0000.png")


def test_depth_is_z_not_ray_length_and_normals_face_the_camera():
    view = _wall_scene().render(_camera())
    assert view.depth.dtype == np.float32
    assert view.depth == pytest.approx(np.full_like(view.depth, 3.0), abs=1e-5)
    assert view.normals.reshape(-1, 3) == pytest.approx(
        np.tile([0.0, 0.0, -1.0], (64 * 48, 1)), abs=1e-6
    )
    points = _camera().unproject_depth(view.depth.astype(np.float64))
    assert points[..., 2] == pytest.approx(np.full((48, 64), 3.0), abs=1e-5)


def test_lambertian_falloff_matches_the_analytic_irradiance():
    raycaster = _wall_scene()
    points = np.array([[0.0, 0.0, 3.0], [1.0, 0.0, 3.0], [0.0, 2.0, 3.0]])
    normal = np.tile([0.0, 0.0, -1.0], (3, 1))
    irradiance = raycaster.irradiance(
        points.astype(np.float32), normal.astype(np.float32), normal.astype(np.float32)
    )
    d = np.linalg.norm(points - [0.0, 0.0, 1.0], axis=1)
    cosine = 2.0 / d
    assert irradiance[:, 0] == pytest.approx(cosine, rel=1e-5)


def test_occluder_casts_a_shadow_under_the_light():
    lit = _wall_scene(with_blocker=False)
    shaded = _wall_scene(with_blocker=True)
    points = np.array([[0.0, 0.0, 3.0], [3.0, 3.0, 3.0]], dtype=np.float32)
    normal = np.tile(np.float32([0.0, 0.0, -1.0]), (2, 1))
    assert shaded.irradiance(points, normal, normal)[0, 0] == 0.0
    assert shaded.irradiance(points, normal, normal)[1, 0] == pytest.approx(
        lit.irradiance(points, normal, normal)[1, 0]
    )


def test_brighter_towards_the_light_and_textured():
    view = _wall_scene(shadows=False).render(_camera(160, 120))
    grey = view.rgb.astype(float).mean(axis=2)
    assert grey[60, 80] > grey[5, 5] + 20
    assert grey[50:70, 70:90].std() > 0.5


def test_distance_and_depth_queries():
    raycaster = _wall_scene()
    assert raycaster.distance(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 2.5]])) == pytest.approx(
        [3.0, 0.5], abs=1e-5
    )
    small = _camera(8, 6)
    assert raycaster.depth(small) == pytest.approx(np.full((6, 8), 3.0), abs=1e-5)
