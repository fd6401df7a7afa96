from __future__ import annotations

import math

import pytest
import torch

from g4splat.geometry.depth import face_camera, mean_curvature, normals_from_depth, pixel_rays, unproject_depth
from g4splat.train.config import DepthLossKind
from g4splat.train.losses import (
    anisotropy_loss,
    curvature_loss,
    curvature_target,
    depth_distortion_loss,
    depth_loss,
    depth_normal_consistency_loss,
    depth_order_loss,
    normal_prior_loss,
    rgb_loss,
    step_schedule,
    structure_factor,
    supervision_valid,
)
from g4splat.train.ssim import gaussian_blur, gaussian_window, ssim, ssim_map

H, W = 40, 48
K = torch.tensor([[50.0, 0.0, 23.5], [0.0, 50.0, 19.5], [0.0, 0.0, 1.0]], dtype=torch.float64)


def rotation_about_x(theta: float) -> torch.Tensor:
    c, s = math.cos(theta), math.sin(theta)
    return torch.tensor([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def random_unit_normals(generator: torch.Generator) -> torch.Tensor:
    """Random unit normals in the y-z plane, so a rotation about x turns each by its angle."""
    n = torch.randn(H, W, 3, generator=generator)
    n[..., 0] = 0.0
    return torch.nn.functional.normalize(n, dim=-1)


# ---- SSIM -------------------------------------------------------------------------------


def test_gaussian_window_is_normalised_and_symmetric():
    g = gaussian_window(11, 1.5)
    assert g.shape == (11, 11)
    assert torch.isclose(g.sum(), torch.tensor(1.0))
    assert torch.allclose(g, g.T) and torch.allclose(g, g.flip(0))
    assert g.argmax() == 5 * 11 + 5


def test_separable_blur_equals_the_2d_zero_padded_convolution():
    images = torch.rand(1, 4, 17, 23, generator=torch.Generator().manual_seed(9), dtype=torch.float64)
    kernel = gaussian_window(11, 1.5, dtype=torch.float64).expand(4, 1, 11, 11)
    reference = torch.nn.functional.conv2d(images, kernel, padding=5, groups=4)
    assert torch.allclose(gaussian_blur(images, 11, 1.5), reference, atol=1e-12)


def test_ssim_of_identical_images_is_one():
    img = torch.rand(32, 40, 3, generator=torch.Generator().manual_seed(0))
    assert torch.isclose(ssim(img, img), torch.tensor(1.0), atol=1e-6)


def test_ssim_of_constant_images_matches_the_luminance_formula_in_the_interior():
    a = torch.full((30, 30, 3), 0.2, dtype=torch.float64)
    b = torch.full((30, 30, 3), 0.7, dtype=torch.float64)
    c1 = 0.01**2
    expected = (2 * 0.2 * 0.7 + c1) / (0.2**2 + 0.7**2 + c1)
    interior = ssim_map(a, b)[5:-5, 5:-5]
    assert torch.allclose(interior, torch.full_like(interior, expected), atol=1e-9)


def test_ssim_drops_with_noise():
    gen = torch.Generator().manual_seed(1)
    img = torch.rand(32, 32, 3, generator=gen)
    noisy = (img + 0.2 * torch.randn(img.shape, generator=gen)).clamp(0, 1)
    assert ssim(img, noisy) < 0.9
    assert torch.isclose(ssim(img, noisy), ssim(noisy, img), atol=1e-6)


# ---- RGB --------------------------------------------------------------------------------


def test_rgb_loss_is_zero_for_identical_images_and_l1_without_ssim():
    gen = torch.Generator().manual_seed(2)
    img = torch.rand(20, 24, 3, generator=gen)
    assert rgb_loss(img, img).abs() < 1e-6
    shifted = img + 0.1
    assert torch.isclose(rgb_loss(shifted, img, lambda_dssim=0.0), torch.tensor(0.1), atol=1e-6)
    other = torch.rand(20, 24, 3, generator=gen)
    assert torch.isclose(rgb_loss(other, img, lambda_dssim=1.0), 1.0 - ssim(other, img), atol=1e-6)
    mixed = rgb_loss(other, img)
    assert torch.isclose(mixed, 0.8 * (other - img).abs().mean() + 0.2 * (1.0 - ssim(other, img)), atol=1e-6)


# ---- 2DGS regularisers ------------------------------------------------------------------


def test_distortion_loss_is_the_scale_free_mean():
    distortion = torch.full((H, W, 1), 0.08)
    assert torch.isclose(depth_distortion_loss(distortion, scale=2.0), torch.tensor(0.02))
    assert depth_distortion_loss(torch.zeros(H, W, 1)) == 0


def test_depth_normal_consistency_is_one_minus_cos():
    gen = torch.Generator().manual_seed(3)
    n = random_unit_normals(gen)
    alpha = torch.ones(H, W, 1)
    assert depth_normal_consistency_loss(n, n, alpha).abs() < 1e-6
    theta = 0.4
    rotated = n @ rotation_about_x(theta).T
    assert torch.isclose(depth_normal_consistency_loss(n, rotated, alpha), torch.tensor(1 - math.cos(theta)), atol=1e-5)
    # Transparent pixels contribute the constant 1 (no depth normal to agree with).
    assert torch.isclose(depth_normal_consistency_loss(n, n, torch.zeros(H, W, 1)), torch.tensor(1.0))


# ---- MAtCha structure loss --------------------------------------------------------------


def test_supervision_valid_rejects_nan_nonpositive_and_masked():
    depth = torch.tensor([[1.0, float("nan")], [0.0, float("inf")]])
    assert supervision_valid(depth).tolist() == [[True, False], [False, False]]
    mask = torch.tensor([[False, True], [True, True]])
    assert not supervision_valid(depth, mask).any()


@pytest.mark.parametrize("s", [0.5, 1.0, 3.0])
def test_log_l1_of_a_scaled_depth_is_abs_log_scale(s):
    gen = torch.Generator().manual_seed(4)
    sup = 1.0 + 4.0 * torch.rand(H, W, generator=gen)
    valid = supervision_valid(sup)
    assert torch.isclose(depth_loss(s * sup, sup, valid), torch.tensor(abs(math.log(s))), atol=1e-5)


def test_log1p_depth_of_an_offset_is_log1p_offset_over_extent():
    sup = torch.full((H, W), 2.0)
    loss = depth_loss(sup + 0.3, sup, supervision_valid(sup), kind=DepthLossKind.LOG1P_ABS, extent=1.5)
    assert torch.isclose(loss, torch.tensor(math.log1p(0.2)), atol=1e-6)


def test_invalid_supervision_never_acts_as_depth():
    gen = torch.Generator().manual_seed(5)
    sup = 1.0 + torch.rand(H, W, generator=gen)
    rendered = (2.0 * sup).requires_grad_(True)
    holes = sup.clone()
    holes[:10] = float("nan")
    holes[10:15] = 0.0
    valid = supervision_valid(holes)
    for kind in DepthLossKind:
        loss = depth_loss(rendered, holes, valid, kind=kind)
        assert torch.isfinite(loss)
        (grad,) = torch.autograd.grad(loss, rendered)
        assert torch.isfinite(grad).all()
        assert (grad[:15] == 0).all() and (grad[15:] != 0).all()
    assert torch.isclose(depth_loss(rendered, holes, valid), torch.tensor(math.log(2.0)), atol=1e-5)


def test_depth_loss_with_no_valid_pixel_is_zero_and_differentiable():
    rendered = torch.ones(H, W, requires_grad=True)
    sup = torch.full((H, W), float("nan"))
    loss = depth_loss(rendered, sup, supervision_valid(sup))
    loss.backward()
    assert loss == 0 and (rendered.grad == 0).all()


def test_normal_prior_loss_is_one_minus_cos_for_a_known_rotation():
    gen = torch.Generator().manual_seed(6)
    n = random_unit_normals(gen)
    valid = torch.ones(H, W, dtype=torch.bool)
    assert normal_prior_loss(n, n, valid).abs() < 1e-6
    theta = 0.7
    assert torch.isclose(
        normal_prior_loss(n, n @ rotation_about_x(theta).T, valid), torch.tensor(1 - math.cos(theta)), atol=1e-5
    )
    # Invalid pixels (here NaN supervision) are skipped.
    bad = n.clone()
    bad[:5] = float("nan")
    valid[:5] = False
    rendered = n.clone().requires_grad_(True)
    loss = normal_prior_loss(rendered, bad, valid)
    loss.backward()
    assert loss.abs() < 1e-6
    assert torch.isfinite(rendered.grad).all() and (rendered.grad[:5] == 0).all()


def test_face_camera_flips_normals_pointing_away():
    away = torch.zeros(H, W, 3, dtype=torch.float64)
    away[..., 2] = 1.0
    faced = face_camera(away, K)
    assert (faced[..., 2] == -1.0).all()
    assert torch.equal(face_camera(faced, K), faced)


def sphere_depth_and_normals(radius: float, distance: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Ray-traced sphere of `radius` centred at z = `distance` on the optical axis."""
    rays = pixel_rays(H, W, K)
    d = torch.nn.functional.normalize(rays, dim=-1)
    c = torch.tensor([0.0, 0.0, distance], dtype=torch.float64)
    b = (d * c).sum(-1)
    disc = b**2 - (distance**2 - radius**2)
    hit = disc > 0
    t = b - torch.sqrt(disc.clamp(min=0))
    points = d * t[..., None]
    normals = torch.nn.functional.normalize(points - c, dim=-1)
    depth = torch.where(hit, points[..., 2], torch.full_like(t, float("nan")))
    return depth, normals, hit


def test_normals_from_depth_recover_plane_and_sphere_normals_facing_the_camera():
    n = torch.nn.functional.normalize(torch.tensor([0.3, -0.2, -1.0], dtype=torch.float64), dim=0)
    depth = -2.0 / (pixel_rays(H, W, K) @ n)
    normals, ok = normals_from_depth(depth, K, torch.ones(H, W, dtype=torch.bool))
    assert ok[1:-1, 1:-1].all() and not ok[:, 0].any()
    assert torch.allclose(normals[ok], n.expand(int(ok.sum()), 3), atol=1e-9)

    sphere_depth, sphere_normals, hit = sphere_depth_and_normals(1.0, 3.0)
    normals, ok = normals_from_depth(sphere_depth, K, hit)
    assert ok.sum() > 200 and not ok[~hit].any()
    assert ((normals[ok] * sphere_normals[ok]).sum(-1) > 0.99).all()  # finite differences at the rim


def test_mean_curvature_of_a_plane_is_zero():
    # A tilted plane n . X = 2 seen by the camera.
    n = torch.nn.functional.normalize(torch.tensor([0.3, -0.2, -1.0], dtype=torch.float64), dim=0)
    rays = pixel_rays(H, W, K)
    depth = -2.0 / (rays @ n)
    points = unproject_depth(depth, K)
    normals = n.expand(H, W, 3)
    curv, ok = mean_curvature(normals, points, torch.ones(H, W, dtype=torch.bool))
    assert ok[1:-1, 1:-1].all() and not ok[0].any()
    assert curv.abs().max() < 1e-9


@pytest.mark.parametrize("radius", [0.5, 2.0])
def test_mean_curvature_of_a_sphere_is_two_over_r(radius):
    depth, normals, hit = sphere_depth_and_normals(radius, distance=3.0 * radius)
    points = unproject_depth(torch.nan_to_num(depth, nan=1.0), K)
    curv, ok = mean_curvature(normals, points, hit)
    assert ok.sum() > 200
    assert torch.allclose(curv[ok], torch.full_like(curv[ok], 2.0 / radius), rtol=0.02)


def test_curvature_loss_zero_for_equal_normals_and_scale_free():
    depth, normals, hit = sphere_depth_and_normals(1.0, 3.0)
    target = curvature_target(normals, depth, K, hit)
    assert curvature_loss(normals, target).abs() < 1e-9
    flat = torch.zeros_like(normals)
    flat[..., 2] = -1.0
    loss = curvature_loss(flat, target)
    assert loss > 0
    # The same scene twice as large gives the same (per-pixel) curvature difference.
    depth2, normals2, hit2 = sphere_depth_and_normals(2.0, 6.0)
    assert torch.isclose(curvature_loss(flat, curvature_target(normals2, depth2, K, hit2)), loss, rtol=1e-6)
    # Footprint-weighted curvature of a sphere: (2 / r) * z / f on average.
    _, ok = mean_curvature(normals, unproject_depth(torch.nan_to_num(depth, nan=1.0), K), hit)
    expected = (2.0 * depth[ok] / 50.0).mean()
    assert torch.isclose(loss, expected, rtol=0.03)


def test_depth_order_loss_zero_for_consistent_order_positive_when_reversed():
    gen = torch.Generator().manual_seed(7)
    sup = 1.0 + torch.rand(H, W, generator=gen, dtype=torch.float64)
    valid = supervision_valid(sup)
    same_order = 3.0 * sup + 1.0
    assert depth_order_loss(same_order, sup, valid, extent=1.0, generator=torch.Generator().manual_seed(0)) == 0
    reversed_order = (5.0 - sup).requires_grad_(True)
    loss = depth_order_loss(reversed_order, sup, valid, extent=1.0, generator=torch.Generator().manual_seed(0))
    assert loss > 0.1
    loss.backward()
    assert torch.isfinite(reversed_order.grad).all() and reversed_order.grad.abs().sum() > 0


def test_depth_order_loss_ignores_invalid_supervision_and_is_seeded():
    gen = torch.Generator().manual_seed(8)
    sup = 1.0 + torch.rand(H, W, generator=gen, dtype=torch.float64)
    sup[:, : W // 2] = float("nan")
    valid = supervision_valid(sup)
    rendered = 5.0 - torch.nan_to_num(sup, nan=0.0)
    # Reversed only on the left (invalid) half: no penalty at all.
    rendered[:, W // 2 :] = 2.0 * sup[:, W // 2 :]
    a = depth_order_loss(rendered, sup, valid, extent=1.0, generator=torch.Generator().manual_seed(1))
    assert torch.isfinite(a) and a == 0
    full = 5.0 - sup.nan_to_num(nan=1.5)
    b1 = depth_order_loss(full, sup, valid, extent=2.0, generator=torch.Generator().manual_seed(2))
    b2 = depth_order_loss(full, sup, valid, extent=2.0, generator=torch.Generator().manual_seed(2))
    assert b1 > 0 and torch.equal(b1, b2)


def test_anisotropy_loss():
    assert anisotropy_loss(torch.tensor([[1.0, 2.0], [3.0, 0.7], [0.1, 0.5]])) == 0
    scales = torch.tensor([[10.0, 1.0], [1.0, 1.0]])
    assert torch.isclose(anisotropy_loss(scales, max_ratio=5.0), torch.tensor(2.5))


def test_structure_factor_halves_every_interval_down_to_the_floor():
    assert structure_factor(0) == 0.5
    assert structure_factor(999) == 0.5
    assert structure_factor(1000) == 0.25
    assert structure_factor(4999) == 0.5 / 16
    assert structure_factor(5000) == 0.5 / 32
    assert structure_factor(6000) == 0.015  # 0.5 / 64 is below the floor
    assert structure_factor(2500, initial=1.0, interval=500, base=3.0, minimum=0.0) == 1.0 / 3**5


def test_step_schedule():
    steps = ((1500, 1.0), (3000, 0.1))
    assert step_schedule(1500, steps) == 0.0
    assert step_schedule(1501, steps) == 1.0
    assert step_schedule(3001, steps) == 0.1
    assert step_schedule(10, ()) == 0.0
