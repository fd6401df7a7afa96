"""Spherical harmonics and normals from depth, on analytic cases."""

from __future__ import annotations

import math

import pytest
import torch

from g4splat.geometry.depth import surface_normals, unproject_depth
from g4splat.render.sh import num_sh_bases, sh_basis, sh_to_rgb


def fibonacci_sphere(n: int) -> torch.Tensor:
    k = torch.arange(n, dtype=torch.float64) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (3 - math.sqrt(5)) * k
    r = torch.sqrt(1 - z * z)
    return torch.stack([r * torch.cos(phi), r * torch.sin(phi), z], dim=-1)


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_sh_basis_is_orthonormal_on_the_sphere(degree):
    dirs = fibonacci_sphere(20_000)
    basis = sh_basis(dirs, degree)
    assert basis.shape == (20_000, num_sh_bases(degree))
    gram = basis.T @ basis * (4 * math.pi / dirs.shape[0])
    torch.testing.assert_close(gram, torch.eye(num_sh_bases(degree), dtype=torch.float64), rtol=0, atol=2e-3)


def test_sh_colour_of_degree_zero_is_view_independent_and_clamped(seed):
    gen = torch.Generator().manual_seed(seed)
    coeffs = torch.randn(50, 16, 3, generator=gen, dtype=torch.float64)
    dirs = torch.randn(50, 3, generator=gen, dtype=torch.float64)
    rgb = sh_to_rgb(coeffs, dirs, 0)
    expected = (0.28209479177387814 * coeffs[:, 0] + 0.5).clamp_min(0.0)
    torch.testing.assert_close(rgb, expected, rtol=0, atol=1e-15)
    torch.testing.assert_close(sh_to_rgb(coeffs, -3.0 * dirs, 0), rgb, rtol=0, atol=1e-15)
    # Higher degrees depend on the direction but not on its length.
    torch.testing.assert_close(sh_to_rgb(coeffs, 5.0 * dirs, 3), sh_to_rgb(coeffs, dirs, 3), rtol=1e-12, atol=1e-12)
    assert not torch.allclose(sh_to_rgb(coeffs, -dirs, 1), sh_to_rgb(coeffs, dirs, 1))


def test_sh_rejects_too_few_coefficients():
    with pytest.raises(ValueError, match="SH coefficients"):
        sh_to_rgb(torch.zeros(3, 4, 3), torch.ones(3, 3), 2)


def test_surface_normals_of_a_plane_seen_in_depth(seed):
    gen = torch.Generator().manual_seed(seed)
    height, width, focal = 24, 32, 30.0
    K = torch.tensor([[focal, 0, 15.5], [0, focal * 1.1, 11.5], [0, 0, 1]], dtype=torch.float64)
    # Facing the camera, tilted up to 45 degrees: with the view's half-diagonal of about 33
    # degrees every pixel's ray meets the plane in front (an unbounded tilt drew planes seen
    # edge-on, behind the camera at the image corners: seed 553579740).
    direction = torch.randn(2, generator=gen, dtype=torch.float64)
    tilt = torch.rand((), generator=gen, dtype=torch.float64) * torch.pi / 4
    xy = direction / direction.norm() * torch.tan(tilt)
    normal = torch.cat([xy, torch.tensor([-1.0], dtype=torch.float64)])
    normal = normal / normal.norm()
    offset = -3.0  # plane n . X = offset, in front of the camera
    ys, xs = torch.meshgrid(torch.arange(height, dtype=torch.float64), torch.arange(width, dtype=torch.float64), indexing="ij")
    rays = torch.stack([xs, ys, torch.ones_like(xs)], dim=-1) @ torch.linalg.inv(K).T
    depth = offset / (rays @ normal)
    assert bool((depth > 0).all())
    points = unproject_depth(depth, K)
    torch.testing.assert_close(points @ normal, torch.full((height, width), offset, dtype=torch.float64))

    normals = surface_normals(points)
    torch.testing.assert_close(normals[1:-1, 1:-1], normal.expand(height - 2, width - 2, 3), rtol=0, atol=1e-10)
    border = torch.ones(height, width, dtype=torch.bool)
    border[1:-1, 1:-1] = False
    assert torch.all(normals[border] == 0)
