"""The chart deformation model: identity at the start, moves along rays, depth encoding bins."""

from __future__ import annotations

import pytest
import torch
from charts_analytic import wall_camera

from g4splat.charts.config import ChartsConfig
from g4splat.charts.model import ChartDeformation, depth_bin_coordinates
from g4splat.geometry.projection import camera_tensors


def _model(depth: torch.Tensor, K: torch.Tensor, radius: float = 5.0) -> ChartDeformation:
    c = ChartsConfig()
    return ChartDeformation(
        depth,
        K,
        grid_resolutions=c.grid_resolutions,
        features_per_grid=c.features_per_grid,
        depth_bins=c.depth_bins,
        mlp_layers=c.mlp_layers,
        mlp_width=c.mlp_width,
        init_range=c.init_range,
        deformation_radius=radius,
        generator=torch.Generator().manual_seed(0),
    )


def _inputs(n: int = 2):
    cams = [wall_camera(float(i)) for i in range(n)]
    K, _ = camera_tensors(cams)
    depth = 2.0 + torch.rand(n, cams[0].height, cams[0].width, generator=torch.Generator().manual_seed(1))
    return depth, K


def test_charts_start_at_their_initial_depth_with_confidence_two():
    depth, K = _inputs()
    state = _model(depth, K)()
    assert state.depth.shape == depth.shape
    # Features of +-1e-4 through a Xavier MLP move points by well under a thousandth of the radius.
    assert float((state.depth.detach() - depth).abs().max()) < 1e-3
    assert torch.allclose(state.confidence, torch.full_like(depth, 2.0))


def test_a_constant_mlp_output_moves_every_pixel_by_the_same_distance_along_its_ray():
    depth, K = _inputs(1)
    model = _model(depth, K, radius=2.0)
    with torch.no_grad():
        model.mlp[-1].weight.zero_()
        model.mlp[-1].bias.fill_(0.05)  # 0.05 x radius 2 = 10 cm along each ray
    moved = model().depth - depth
    h, w = depth.shape[1:]
    cx, cy, f = float(K[0, 0, 2]), float(K[0, 1, 2]), float(K[0, 0, 0])
    v, u = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    cosine = 1.0 / torch.sqrt(1.0 + ((u - cx) / f) ** 2 + ((v - cy) / f) ** 2)
    assert torch.allclose(moved[0], 0.1 * cosine, atol=1e-5)


def test_parameter_groups_cover_every_parameter_once_and_all_get_gradients():
    depth, K = _inputs()
    model = _model(depth, K)
    groups = model.parameter_groups()
    grouped = [id(p) for params in groups.values() for p in params]
    assert sorted(grouped) == sorted(id(p) for p in model.parameters())
    state = model()
    (state.depth.sum() + state.confidence.sum()).backward()
    assert all(p.grad is not None for p in model.parameters())


def test_depth_bin_coordinates_are_monotonic_and_span_the_bins():
    depth = torch.linspace(1.0, 5.0, 600).reshape(1, 20, 30)
    coords = depth_bin_coordinates(depth, 30)
    flat = coords.flatten()
    assert float(flat.min()) == 0.0 and float(flat.max()) == pytest.approx(29.0)
    assert (flat[1:] >= flat[:-1] - 1e-6).all()
    # Quantile bins: each holds about the same number of pixels.
    counts = torch.bincount(flat.floor().long(), minlength=30)
    assert counts.min() >= 15 and counts.max() <= 25
