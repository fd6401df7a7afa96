"""The learnable chart deformation of MAtCha (Guédon et al., CVPR 2025, Sec. 3.2).

Each chart (one view's depth map) moves its pixels along their rays by an offset that a small
MLP predicts from features: multi-resolution 2D feature grids over the chart's image plane plus a
learnable encoding of the pixel's initial depth (bins at the chart's depth quantiles). The MLP
is shared by all charts; the released code's `DeformationMultiMLP` gives each chart its own head.
Features start at +-1e-4, so every chart starts at its initial depth. Each pixel also carries a
learnable confidence C = 1 + exp(c), c starting at 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from g4splat.geometry.projection import pixel_grid, to_grid


@dataclass(frozen=True)
class ChartState:
    """The charts at one step. depth, confidence: [N, H, W] (confidence >= 1)."""

    depth: Tensor
    confidence: Tensor


def depth_bin_coordinates(depth: Tensor, bins: int) -> Tensor:
    """Continuous bin coordinates in [0, bins - 1] of each pixel's depth within its own chart.

    Bin edges are the chart's depth quantiles 0, 1/bins, ..., (bins - 1)/bins (MAtCha), and a
    depth between two edges gets the linear position between their indices; depths at or above
    the last edge get bins - 1.

    Args:
        depth: [N, H, W] initial depth.
        bins: number of bins, >= 2.
    Returns:
        [N, H, W] float coordinates.
    """
    n = depth.shape[0]
    flat = depth.reshape(n, -1)
    levels = torch.arange(bins, dtype=flat.dtype, device=flat.device) / bins
    edges = torch.quantile(flat, levels, dim=1).T.contiguous()  # [N, bins]
    index = torch.searchsorted(edges, flat.contiguous(), right=True) - 1
    index = index.clamp(0, bins - 1)
    lower = edges.gather(1, index)
    upper = edges.gather(1, (index + 1).clamp(max=bins - 1))
    span = (upper - lower).clamp(min=1e-12)
    frac = torch.where(index < bins - 1, ((flat - lower) / span).clamp(0.0, 1.0), torch.zeros_like(flat))
    coords = index.to(flat.dtype) + frac
    return coords.reshape(depth.shape)


class ChartDeformation(nn.Module):
    """Deformable charts.

    Args:
        depth: [N, H, W] initial depths, finite and > 0 (in the optimisation frame).
        K: [N, 3, 3] intrinsics of the charts (at [H, W]).
        grid_resolutions: grid sizes as fractions of (H, W); each grid has >= 2 x 2 cells.
        features_per_grid: features per grid cell; the MLP input is this x len(grid_resolutions).
        depth_bins: bins of the depth encoding.
        mlp_layers, mlp_width: hidden layers and their width.
        init_range: features start uniform in [-init_range, init_range].
        deformation_radius: the MLP output times this is the displacement along the ray.
        generator: seeds the initial features and MLP weights.
    """

    def __init__(
        self,
        depth: Tensor,
        K: Tensor,
        *,
        grid_resolutions: Sequence[float],
        features_per_grid: int,
        depth_bins: int,
        mlp_layers: int,
        mlp_width: int,
        init_range: float,
        deformation_radius: float,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        n, h, w = depth.shape
        if K.shape != (n, 3, 3):
            raise ValueError(f"K must be [{n}, 3, 3], got {list(K.shape)}")
        self.register_buffer("initial_depth", depth.detach().clone())
        self.deformation_radius = float(deformation_radius)
        feature_dim = features_per_grid * len(grid_resolutions)

        def uniform(*shape: int) -> nn.Parameter:
            return nn.Parameter(init_range * (2.0 * torch.rand(*shape, generator=generator) - 1.0))

        self.grids = nn.ParameterList(
            [uniform(n, features_per_grid, max(2, int(r * h)), max(2, int(r * w))) for r in grid_resolutions]
        )
        self.depth_encoding = uniform(n, depth_bins, feature_dim)
        self.confidence_logit = nn.Parameter(torch.zeros(n, h, w))

        layers: list[nn.Module] = []
        width_in = feature_dim
        for _ in range(mlp_layers):
            layers += [nn.Linear(width_in, mlp_width), nn.ReLU()]
            width_in = mlp_width
        layers.append(nn.Linear(width_in, 1))
        self.mlp = nn.Sequential(*layers)
        for layer in self.mlp:
            if isinstance(layer, nn.Linear):
                nn.init.xavier_uniform_(layer.weight, generator=generator)
                nn.init.zeros_(layer.bias)

        uv = pixel_grid(h, w)
        self.register_buffer("grid", to_grid(uv, h, w)[None].expand(n, h, w, 2).contiguous())
        coords = depth_bin_coordinates(depth.detach(), depth_bins)
        lower = coords.floor().long().clamp(max=depth_bins - 1)
        self.register_buffer("bin_lower", lower)
        self.register_buffer("bin_upper", (lower + 1).clamp(max=depth_bins - 1))
        self.register_buffer("bin_frac", coords - lower.to(coords.dtype))
        rays = torch.cat([uv, torch.ones_like(uv[..., :1])], dim=-1)
        ray_norm = torch.einsum("nij,hwj->nhwi", torch.linalg.inv(K.to(torch.float64)), rays.double()).norm(dim=-1)
        self.register_buffer("ray_norm", ray_norm.to(depth.dtype))

    def parameter_groups(self) -> dict[str, list[nn.Parameter]]:
        """Parameters by learning-rate group: 'encodings', 'mlp', 'confidence'."""
        return {
            "encodings": [*self.grids, self.depth_encoding],
            "mlp": list(self.mlp.parameters()),
            "confidence": [self.confidence_logit],
        }

    def features(self) -> Tensor:
        """[N, H, W, F] grid features plus depth encoding, per pixel."""
        sampled = [
            F.grid_sample(g, self.grid, mode="bilinear", padding_mode="border", align_corners=False)
            for g in self.grids
        ]
        grid_features = torch.cat(sampled, dim=1).permute(0, 2, 3, 1)  # [N, H, W, F]
        n = self.depth_encoding.shape[0]
        table = self.depth_encoding
        index = torch.arange(n, device=table.device)[:, None, None]
        lo = table[index, self.bin_lower]
        hi = table[index, self.bin_upper]
        frac = self.bin_frac[..., None]
        return grid_features + (1.0 - frac) * lo + frac * hi

    def forward(self) -> ChartState:
        offset = self.deformation_radius * self.mlp(self.features())[..., 0]  # along the ray
        depth = self.initial_depth + offset / self.ray_norm
        return ChartState(depth=depth, confidence=1.0 + torch.exp(self.confidence_logit))
