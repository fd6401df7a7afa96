"""The batched chart structure against the per-chart loop over `g4splat.geometry.depth` it replaced."""

from __future__ import annotations

import torch

from g4splat.charts.losses import chart_structure
from g4splat.geometry.depth import mean_curvature, normals_from_depth, unproject_depth


def _reference(depth: torch.Tensor, K: torch.Tensor) -> tuple[torch.Tensor, ...]:
    normals, normals_ok, curvature, curvature_ok = [], [], [], []
    for i in range(depth.shape[0]):
        valid = torch.isfinite(depth[i]) & (depth[i] > 0)
        n, n_ok = normals_from_depth(depth[i], K[i], valid)
        k, k_ok = mean_curvature(n, unproject_depth(torch.where(valid, depth[i], torch.ones_like(depth[i])), K[i]), n_ok)
        normals.append(n)
        normals_ok.append(n_ok)
        curvature.append(k * depth[i] / torch.sqrt(K[i, 0, 0] * K[i, 1, 1]).to(depth))
        curvature_ok.append(k_ok)
    return torch.stack(normals), torch.stack(normals_ok), torch.stack(curvature), torch.stack(curvature_ok)


def _inputs(seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    n, h, w = 3, 20, 27
    v, u = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    depth = 2.0 + 0.05 * u + 0.3 * torch.sin(0.4 * v)[None] + 0.02 * torch.rand(n, h, w, generator=g)
    depth[0, 5, 7] = float("nan")  # holes and a non-positive depth invalidate their neighbourhoods
    depth[1, 10:12, 3] = -1.0
    K = torch.stack([
        torch.tensor([[30.0 + 5 * i, 0.3 * i, w / 2.0 + i], [0.0, 28.0 + 4 * i, h / 2.0 - i], [0.0, 0.0, 1.0]])
        for i in range(n)
    ])  # fmt: skip
    return depth, K


def test_batched_structure_matches_the_per_chart_loop():
    depth, K = _inputs(0)
    fast = chart_structure(depth, K)
    normals, normals_ok, curvature, curvature_ok = _reference(depth, K)
    assert torch.equal(fast.normals_valid, normals_ok) and torch.equal(fast.curvature_valid, curvature_ok)
    assert torch.allclose(fast.normals, normals, atol=1e-6)
    assert torch.allclose(fast.curvature, curvature, atol=1e-6, equal_nan=True)  # NaN depth, NaN x 0 curvature
    assert normals_ok.sum() > 0.8 * normals_ok.numel() and float(curvature.nan_to_num().abs().max()) > 1e-3


def test_batched_structure_gradients_match_the_per_chart_loop():
    depth, K = _inputs(1)
    depth = torch.nan_to_num(depth, nan=2.0).abs().requires_grad_()
    g = torch.Generator().manual_seed(2)
    wn, wk = torch.randn(*depth.shape, 3, generator=g), torch.randn(depth.shape, generator=g)
    fast = chart_structure(depth, K)
    (grad_fast,) = torch.autograd.grad((fast.normals * wn).sum() + (fast.curvature * wk).sum(), depth)
    normals, _, curvature, _ = _reference(depth, K)
    (grad_reference,) = torch.autograd.grad((normals * wn).sum() + (curvature * wk).sum(), depth)
    assert torch.allclose(grad_fast, grad_reference, rtol=1e-4, atol=1e-5 * float(grad_reference.abs().max()))
