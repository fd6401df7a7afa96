"""Analytic cases of semantics.md, on both backends: depth, normals, median, early stop, alpha."""

from __future__ import annotations

import math

import pytest
import torch

from g4splat.render import RasterConfig, rasterize_surfels

BACKENDS = ["torch", "cpu"]
F64 = torch.float64


def camera(width: int, height: int, focal: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Identity pose; principal point on the centre pixel (integer coordinates)."""
    K = torch.tensor([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]], dtype=F64)
    return torch.eye(4, dtype=F64), K


def quat_about_x(angle: float) -> list[float]:
    return [math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]


def render(means, quats, scales, opacities, colors, w2c, K, width, height, backend, **kw):
    t = lambda v: torch.as_tensor(v, dtype=F64)  # noqa: E731
    return rasterize_surfels(
        t(means), t(quats), t(scales), t(opacities), t(colors), w2c, K, width, height, backend=backend, **kw
    )


def random_rotation(seed: int) -> torch.Tensor:
    q = torch.randn(4, generator=torch.Generator().manual_seed(seed), dtype=F64)
    q = q / q.norm()
    w, x, y, z = q
    return torch.tensor(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ],
        dtype=F64,
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_tilted_surfel_has_the_ray_plane_depth_and_its_normal(cpu_ext, backend, seed):
    width, height, focal = 41, 31, 40.0
    _, K = camera(width, height, focal)
    gen = torch.Generator().manual_seed(seed)
    angle = 0.2 + 0.6 * float(torch.rand(1, generator=gen))
    depth = 1.5 + float(torch.rand(1, generator=gen))
    # A random rigid camera: the surfel is placed in camera coordinates and moved to the world.
    R = random_rotation(seed)
    t = torch.randn(3, generator=gen, dtype=F64)
    w2c = torch.eye(4, dtype=F64)
    w2c[:3, :3], w2c[:3, 3] = R, t
    centre_cam = torch.tensor([0.0, 0.0, depth], dtype=F64)
    centre = R.T @ (centre_cam - t)
    tilt = torch.tensor(quat_about_x(angle), dtype=F64)
    # World rotation = R^T (camera-frame tilt); as a quaternion via the rotation matrix.
    w, x = float(tilt[0]), float(tilt[1])
    tilt_m = torch.tensor([[1, 0, 0], [0, 1 - 2 * x * x, -2 * w * x], [0, 2 * w * x, 1 - 2 * x * x]], dtype=F64)
    world_rot = R.T @ tilt_m
    quat = _quat_from_matrix(world_rot)
    out = render([centre.tolist()], [quat], [[0.3, 0.3]], [0.9], [[0.2, 0.5, 0.7]], w2c, K, width, height, backend)

    covered = out.alpha[..., 0] > 0
    assert int(covered.sum()) > 200
    # Analytic depth: ray K^-1 (x, y, 1) meets the plane n . X = n . c at z = n . c / n . ray.
    normal_cam = tilt_m[:, 2]
    ys, xs = torch.meshgrid(torch.arange(height, dtype=F64), torch.arange(width, dtype=F64), indexing="ij")
    rays = torch.stack([(xs - K[0, 2]) / focal, (ys - K[1, 2]) / focal, torch.ones_like(xs)], dim=-1)
    z_true = (normal_cam @ centre_cam) / (rays @ normal_cam)
    torch.testing.assert_close(out.depth_expected[..., 0][covered], z_true[covered], rtol=1e-9, atol=0.0)
    # One surfel: the median is its depth wherever it alone brings transmittance to <= 0.5.
    opaque = out.alpha[..., 0] >= 0.5
    torch.testing.assert_close(out.depth_median[..., 0][opaque], z_true[opaque], rtol=1e-9, atol=0.0)
    assert torch.all(out.depth_median[..., 0][~opaque] == 0)

    facing = -normal_cam if float(normal_cam @ centre_cam) > 0 else normal_cam
    expected_cam = out.alpha * facing
    torch.testing.assert_close(out.normals_camera, expected_cam, rtol=0, atol=1e-12)
    torch.testing.assert_close(out.normals_world, out.alpha * (R.T @ facing), rtol=0, atol=1e-12)
    # Depth-derived normals agree with the plane inside the footprint (all 8 neighbours covered).
    inner = torch.nn.functional.max_pool2d((~covered).double()[None, None], 3, 1, 1)[0, 0] == 0
    inner[[0, -1], :] = False
    inner[:, [0, -1]] = False
    assert int(inner.sum()) > 50
    torch.testing.assert_close(out.normals_from_depth[inner], facing.expand(int(inner.sum()), 3), rtol=0, atol=1e-9)


def _quat_from_matrix(R: torch.Tensor) -> list[float]:
    from g4splat_shared.camera import rotation_to_quaternion

    return rotation_to_quaternion(R.numpy()).tolist()


def stacked(opacities: list[float], depths: list[float], colors: list[list[float]], backend: str, **kw):
    """Large frontal surfels centred on the centre pixel, where G = 1 exactly."""
    width, height = 9, 7
    w2c, K = camera(width, height, 20.0)
    n = len(opacities)
    means = [[0.0, 0.0, z] for z in depths]
    out = render(means, [[1.0, 0.0, 0.0, 0.0]] * n, [[2.0, 2.0]] * n, opacities, colors, w2c, K, width, height,
                 backend, **kw)  # fmt: skip
    return out, (height // 2, width // 2)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    ("front", "back", "median"),
    [(0.3, 0.6, 2.0), (0.6, 0.3, 1.0), (0.2, 0.2, 0.0), (0.7, 0.9, 1.0), (0.45, 0.2, 2.0)],
)
def test_median_depth_of_two_stacked_surfels(cpu_ext, backend, front, back, median):
    c1, c2, bg = [0.9, 0.1, 0.2], [0.1, 0.8, 0.3], torch.tensor([0.3, 0.3, 0.9], dtype=F64)
    out, (cy, cx) = stacked([back, front], [2.0, 1.0], [c2, c1], backend, background=bg)
    w1, w2 = front, back * (1 - front)
    t_final = (1 - front) * (1 - back)
    assert float(out.depth_median[cy, cx, 0]) == pytest.approx(median, abs=1e-12)
    assert float(out.alpha[cy, cx, 0]) == pytest.approx(1 - t_final, abs=1e-12)
    assert float(out.depth_expected[cy, cx, 0]) == pytest.approx((w1 * 1.0 + w2 * 2.0) / (w1 + w2), abs=1e-12)
    assert float(out.distortion[cy, cx, 0]) == pytest.approx(w1 * w2 * (2.0 - 1.0) ** 2, abs=1e-12)
    expected_rgb = w1 * torch.tensor(c1, dtype=F64) + w2 * torch.tensor(c2, dtype=F64) + t_final * bg
    torch.testing.assert_close(out.rgb[cy, cx], expected_rgb, rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_compositing_stops_before_transmittance_drops_below_1e4(cpu_ext, backend):
    # alpha 0.8 each: T = 0.2^k; the sixth surfel would take T to 6.4e-5 < 1e-4, so five count.
    n = 8
    colors = [[0.0, 1.0, 0.0]] * 5 + [[1.0, 0.0, 0.0]] * 3
    depths = [1.0 + 0.5 * k for k in range(n)]
    width, height = 9, 7
    w2c, K = camera(width, height, 20.0)
    colors_t = torch.tensor(colors, dtype=F64, requires_grad=True)
    t = lambda v: torch.tensor(v, dtype=F64)  # noqa: E731
    out = rasterize_surfels(
        t([[0.0, 0.0, z] for z in depths]), t([[1.0, 0.0, 0.0, 0.0]] * n), t([[2.0, 2.0]] * n), t([0.8] * n),
        colors_t, w2c, K, width, height, backend=backend,
    )  # fmt: skip
    cy, cx = height // 2, width // 2
    assert float(out.alpha[cy, cx, 0]) == pytest.approx(1 - 0.2**5, abs=1e-12)
    assert float(out.rgb[cy, cx, 0]) == 0.0
    assert float(out.rgb[cy, cx, 1]) == pytest.approx(1 - 0.2**5, abs=1e-12)
    out.rgb[cy, cx].sum().backward()
    assert torch.all(colors_t.grad[5:] == 0)
    assert torch.all(colors_t.grad[:5, 1] > 0)


def single_surfel(opacity: float, backend: str, scale: float = 0.05):
    width, height = 23, 17
    w2c, K = camera(width, height, 60.0)
    opacities = torch.tensor([opacity], dtype=F64, requires_grad=True)
    out = rasterize_surfels(
        torch.tensor([[0.0, 0.0, 1.0]], dtype=F64), torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=F64),
        torch.tensor([[scale, scale]], dtype=F64), opacities, torch.tensor([[0.5, 0.5, 0.5]], dtype=F64),
        w2c, K, width, height, backend=backend,
    )  # fmt: skip
    ys, xs = torch.meshgrid(torch.arange(height, dtype=F64), torch.arange(width, dtype=F64), indexing="ij")
    d2 = (xs - K[0, 2]) ** 2 + (ys - K[1, 2]) ** 2
    sigma_px = scale * 60.0
    rho = torch.minimum(d2 / sigma_px**2, 2.0 * d2)  # frontal: rho_3d = |d|^2 / sigma^2
    return out, opacities, torch.exp(-0.5 * rho)


@pytest.mark.parametrize("backend", BACKENDS)
def test_alpha_is_clamped_and_skipped_below_one_over_255(cpu_ext, backend):
    config = RasterConfig()
    out, opacities, G = single_surfel(0.6, backend)
    raw = 0.6 * G
    kept = raw >= config.alpha_min
    assert bool((~kept).any()) and bool(kept.any())
    expected = torch.where(kept, raw, torch.zeros_like(raw))
    torch.testing.assert_close(out.alpha[..., 0], expected, rtol=1e-12, atol=0.0)
    assert torch.all(out.alpha[..., 0][~kept] == 0)

    out, opacities, G = single_surfel(0.999, backend)
    raw = 0.999 * G
    cy, cx = 8, 11
    assert float(out.alpha[cy, cx, 0]) == pytest.approx(config.alpha_max, abs=1e-15)
    out.alpha.sum().backward()
    free = (raw >= config.alpha_min) & (raw <= config.alpha_max)
    # d alpha / d opacity = G where neither clamped nor skipped, 0 elsewhere.
    assert float(opacities.grad[0]) == pytest.approx(float(G[free].sum()), rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_surfel_below_alpha_min_is_culled(cpu_ext, backend):
    out, _, _ = single_surfel(0.5 / 255, backend, scale=0.2)
    assert int(out.radii[0]) == 0
    assert torch.all(out.alpha == 0)
    assert torch.all(out.rgb == 0)
