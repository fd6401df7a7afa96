from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.render.checkpoint import load_checkpoint, save_checkpoint
from g4splat.render.surfel_model import (
    SurfelModel,
    quaternion_from_z_to,
    quaternion_to_matrix,
    rgb_to_sh_dc,
    sh_dc_to_rgb,
)
from g4splat.train.init_from_points import estimate_normals, neighbour_scales, surfels_from_points


def random_model(n: int, seed: int = 0) -> SurfelModel:
    gen = torch.Generator().manual_seed(seed)
    return SurfelModel(
        means=torch.randn(n, 3, generator=gen),
        quats=torch.randn(n, 4, generator=gen),
        log_scales=torch.randn(n, 2, generator=gen) - 3,
        opacity_logits=torch.randn(n, generator=gen),
        sh_dc=torch.randn(n, 1, 3, generator=gen),
        sh_rest=torch.randn(n, 15, 3, generator=gen) * 0.1,
    )


def test_quaternion_to_matrix_is_a_rotation():
    q = torch.randn(64, 4, generator=torch.Generator().manual_seed(0))
    R = quaternion_to_matrix(q)
    eye = torch.eye(3).expand(64, 3, 3)
    assert torch.allclose(R @ R.transpose(1, 2), eye, atol=1e-5)
    assert torch.allclose(torch.linalg.det(R), torch.ones(64), atol=1e-5)
    assert torch.allclose(quaternion_to_matrix(torch.tensor([[2.0, 0, 0, 0]])), torch.eye(3)[None])


def test_quaternion_from_z_maps_z_onto_each_normal():
    normals = torch.randn(100, 3, generator=torch.Generator().manual_seed(1))
    normals = torch.cat([normals, torch.tensor([[0.0, 0, 1], [0.0, 0, -1], [0.0, 0, -5]])])
    R = quaternion_to_matrix(quaternion_from_z_to(normals))
    assert torch.allclose(R[:, :, 2], torch.nn.functional.normalize(normals, dim=-1), atol=1e-5)


def test_sh_dc_round_trip():
    rgb = torch.rand(10, 3)
    assert torch.allclose(sh_dc_to_rgb(rgb_to_sh_dc(rgb)), rgb, atol=1e-6)


def test_model_activations_shapes_and_sh_degree():
    m = random_model(7)
    assert m.num_surfels == 7
    assert m.scales.shape == (7, 2) and (m.scales > 0).all()
    assert ((m.opacities > 0) & (m.opacities < 1)).all()
    assert torch.allclose(m.unit_quats.norm(dim=-1), torch.ones(7))
    assert m.sh.shape == (7, 16, 3)
    assert torch.allclose(m.normals().norm(dim=-1), torch.ones(7), atol=1e-5)
    assert m.active_sh_degree == 0
    for _ in range(5):
        m.step_sh_degree()
    assert m.active_sh_degree == 3
    assert {name for name, _ in m.named_parameters()} == set(SurfelModel.PARAMETER_NAMES)


def test_model_rejects_bad_shapes():
    with pytest.raises(ValueError, match="log_scales"):
        SurfelModel(
            torch.zeros(3, 3), torch.zeros(3, 4), torch.zeros(3, 3), torch.zeros(3),
            torch.zeros(3, 1, 3), torch.zeros(3, 15, 3),
        )  # fmt: skip


def test_neighbour_scales_on_a_grid_equal_the_spacing():
    h = 0.05
    u, v = np.meshgrid(np.arange(10), np.arange(10))
    pts = np.stack([u.ravel() * h, v.ravel() * h, np.zeros(100)], axis=1)
    scales = neighbour_scales(pts)
    interior = (u.ravel() > 0) & (u.ravel() < 9) & (v.ravel() > 0) & (v.ravel() < 9)
    assert np.allclose(scales[interior], h)
    assert neighbour_scales(pts[:1]).shape == (1,)


def test_surfels_from_points_follow_normals_colours_and_opacity():
    gen = np.random.default_rng(0)
    pts = gen.normal(size=(50, 3))
    normals = gen.normal(size=(50, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    colors = gen.integers(0, 256, size=(50, 3), dtype=np.uint8)
    m = surfels_from_points(pts, colors, normals)
    assert torch.allclose(m.normals(), torch.from_numpy(normals).float(), atol=1e-5)
    assert torch.allclose(sh_dc_to_rgb(m.sh_dc[:, 0]), torch.from_numpy(colors / 255.0).float(), atol=1e-5)
    assert torch.allclose(m.opacities, torch.full((50,), 0.1))
    assert torch.allclose(m.scales[:, 0], m.scales[:, 1])
    assert torch.allclose(m.scales[:, 0], torch.from_numpy(neighbour_scales(pts)).float())
    assert (m.sh_rest == 0).all() and m.active_sh_degree == 0


def plane_points(normal: np.ndarray, n: int = 400, seed: int = 0) -> np.ndarray:
    normal = normal / np.linalg.norm(normal)
    a = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    uv = np.random.default_rng(seed).uniform(-1, 1, size=(n, 2))
    return uv[:, :1] * a + uv[:, 1:] * b + 0.5 * normal


def test_estimated_normals_are_plane_normals_oriented_toward_cameras():
    normal = np.array([0.2, 0.3, 1.0])
    normal /= np.linalg.norm(normal)
    pts = plane_points(normal)
    raw = estimate_normals(pts)
    assert np.allclose(np.abs(raw @ normal), 1.0, atol=1e-6)

    # A camera on the side the normal points to, and one looking from the other side.
    for side in (1.0, -1.0):
        eye = 0.5 * normal + side * 3.0 * normal
        cam = Camera(K=intrinsics_from_fov(64, 48, 90), width=64, height=48,
                     world_to_camera=look_at(eye, 0.5 * normal, np.array([0.0, 1.0, 0.0])))  # fmt: skip
        oriented = estimate_normals(pts, cameras=[cam])
        assert np.allclose(oriented @ (side * normal), 1.0, atol=1e-6)


def test_init_estimates_normals_when_missing():
    normal = np.array([0.0, 0.0, 1.0])
    m = surfels_from_points(plane_points(normal, n=200))
    assert torch.allclose(m.normals()[:, 2].abs(), torch.ones(200), atol=1e-5)


def test_checkpoint_round_trip_is_atomic(tmp_path):
    m = random_model(11, seed=3)
    m.step_sh_degree()
    path = save_checkpoint(m, tmp_path / "ckpt" / "surfels.pt", metadata={"iterations": 42, "seed": 7})
    assert sorted(p.name for p in path.parent.iterdir()) == ["surfels.pt"]
    loaded, meta = load_checkpoint(path)
    assert meta == {"iterations": 42, "seed": 7}
    assert loaded.active_sh_degree == 1 and loaded.max_sh_degree == 3
    for name in SurfelModel.PARAMETER_NAMES:
        assert torch.equal(getattr(loaded, name), getattr(m, name))
    (tmp_path / "other.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(pickle.UnpicklingError):
        load_checkpoint(tmp_path / "other.pt")
    torch.save({"format": "something else"}, tmp_path / "wrong.pt")
    with pytest.raises(ValueError, match="checkpoint"):
        load_checkpoint(tmp_path / "wrong.pt")
