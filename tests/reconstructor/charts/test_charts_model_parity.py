"""The chart model's fast forward (blocked MLP, separable grid interpolation, embedding-bag depth
encoding) against the straightforward one it replaced: same values and gradients up to round-off."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from g4splat.charts.blocked_mlp import HiddenStore, blocked_mlp, linear_layers
from g4splat.charts.config import ChartsConfig
from g4splat.charts.model import ChartDeformation, depth_bin_coordinates
from g4splat.geometry.projection import pixel_grid, to_grid


def _reference_forward(model: ChartDeformation, depth_bins: int) -> torch.Tensor:
    """The original: grid_sample of every grid, gathered depth bins, autograd through nn.Sequential."""
    n, h, w = model.initial_depth.shape
    grid = to_grid(pixel_grid(h, w), h, w)[None].expand(n, h, w, 2)
    sampled = [F.grid_sample(g, grid, mode="bilinear", padding_mode="border", align_corners=False) for g in model.grids]
    grid_features = torch.cat(sampled, dim=1).permute(0, 2, 3, 1)
    coords = depth_bin_coordinates(model.initial_depth, depth_bins)
    lower = coords.floor().long().clamp(max=depth_bins - 1)
    upper = (lower + 1).clamp(max=depth_bins - 1)
    frac = (coords - lower.to(coords.dtype))[..., None]
    index = torch.arange(n)[:, None, None]
    table = model.depth_encoding
    features = grid_features + (1.0 - frac) * table[index, lower] + frac * table[index, upper]
    offset = model.deformation_radius * model.mlp(features)[..., 0]
    return model.initial_depth + offset / model.ray_norm


def _model(n: int, h: int, w: int, seed: int) -> ChartDeformation:
    c = ChartsConfig()
    g = torch.Generator().manual_seed(seed)
    depth = 1.0 + 3.0 * torch.rand(n, h, w, generator=g)
    K = torch.tensor([[0.9 * w, 0.0, w / 2.0], [0.0, 0.9 * w, h / 2.0], [0.0, 0.0, 1.0]]).expand(n, 3, 3).clone()
    model = ChartDeformation(
        depth, K, grid_resolutions=c.grid_resolutions, features_per_grid=c.features_per_grid, depth_bins=c.depth_bins,
        mlp_layers=c.mlp_layers, mlp_width=c.mlp_width, init_range=c.init_range, deformation_radius=5.0, generator=g,
    )  # fmt: skip
    with torch.no_grad():  # features far from their +-1e-4 start, so every path carries signal
        for p in [*model.grids, model.depth_encoding]:
            p.copy_(torch.randn(p.shape, generator=g))
        for p in model.mlp.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))
    return model


def _grads(model: nn.Module, value: torch.Tensor, weight: torch.Tensor) -> list[torch.Tensor]:
    """Gradients of every parameter the depth depends on (all but the confidence)."""
    model.zero_grad(set_to_none=True)
    (value * weight).sum().backward()
    return [p.grad.clone() for name, p in model.named_parameters() if name != "confidence_logit"]


@pytest.mark.parametrize("shape", [(3, 24, 32), (2, 17, 29)])
def test_model_forward_and_gradients_match_the_reference(shape):
    model = _model(*shape, seed=3)
    weight = torch.randn(shape, generator=torch.Generator().manual_seed(4))
    fast = model().depth
    reference = _reference_forward(model, ChartsConfig().depth_bins)
    assert torch.allclose(fast, reference, rtol=1e-5, atol=1e-5)
    fast_grads = _grads(model, model().depth, weight)
    reference_grads = _grads(model, _reference_forward(model, ChartsConfig().depth_bins), weight)
    for a, b in zip(fast_grads, reference_grads, strict=True):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-5 * float(b.abs().max())), float((a - b).abs().max())


@pytest.mark.parametrize("rows,block", [(50, 7), (64, 64), (10, 100)])
def test_blocked_mlp_matches_nn_sequential(rows, block):
    g = torch.Generator().manual_seed(rows)
    mlp = nn.Sequential(nn.Linear(6, 5), nn.ReLU(), nn.Linear(5, 5), nn.ReLU(), nn.Linear(5, 2))
    x = torch.randn(rows, 6, generator=g, requires_grad=True)
    weight = torch.randn(rows, 2, generator=g)
    fast = blocked_mlp(x, linear_layers(mlp), HiddenStore(), block=block)
    reference = mlp(x)
    assert torch.allclose(fast, reference, atol=1e-6)
    fast_grads = torch.autograd.grad((fast * weight).sum(), [x, *mlp.parameters()])
    reference_grads = torch.autograd.grad((reference * weight).sum(), [x, *mlp.parameters()])
    for a, b in zip(fast_grads, reference_grads, strict=True):
        assert torch.allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("rows,block", [(50, 7), (10, 100)])
def test_blocked_mlp_without_grad_matches_nn_sequential(rows, block):
    g = torch.Generator().manual_seed(rows)
    mlp = nn.Sequential(nn.Linear(6, 5), nn.ReLU(), nn.Linear(5, 3), nn.ReLU(), nn.Linear(3, 2))
    x = torch.randn(rows, 6, generator=g)
    with torch.no_grad():
        assert torch.allclose(blocked_mlp(x, linear_layers(mlp), HiddenStore(), block=block), mlp(x), atol=1e-6)


def test_blocked_mlp_store_is_reused_and_a_stale_backward_is_refused():
    g = torch.Generator().manual_seed(0)
    mlp = nn.Sequential(nn.Linear(4, 8), nn.ReLU(), nn.Linear(8, 1))
    x = torch.randn(30, 4, generator=g, requires_grad=True)
    store = HiddenStore()
    first = blocked_mlp(x, linear_layers(mlp), store, block=8)
    second = blocked_mlp(2.0 * x, linear_layers(mlp), store, block=8)
    second.sum().backward()  # the latest forward's backward reads what it wrote
    reference = torch.autograd.grad(mlp(2.0 * x).sum(), x)[0]
    assert torch.allclose(x.grad, reference, atol=1e-6)
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        first.sum().backward()


def test_linear_layers_refuses_other_stacks():
    with pytest.raises(ValueError):
        linear_layers(nn.Sequential(nn.Linear(2, 2), nn.Tanh(), nn.Linear(2, 1)))
