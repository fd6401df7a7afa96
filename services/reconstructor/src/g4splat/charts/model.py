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
from typing import Any

import torch
from torch import Tensor, nn

from g4splat.charts.blocked_mlp import HiddenStore, blocked_mlp, linear_layers
from g4splat.geometry.projection import pixel_grid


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
        self.hidden_store = HiddenStore()
        for layer in self.mlp:
            if isinstance(layer, nn.Linear):
                nn.init.xavier_uniform_(layer.weight, generator=generator)
                nn.init.zeros_(layer.bias)

        uv = pixel_grid(h, w)
        # The grids are sampled at the same pixel centres every iteration: bilinear sampling
        # (grid_sample, border padding, align_corners False) is then a fixed separable linear map.
        for k, g in enumerate(self.grids):
            self.register_buffer(f"interpolation_y{k}", _interpolation_matrix(h, g.shape[2]))  # [H, h_k]
            self.register_buffer(f"interpolation_x{k}", _interpolation_matrix(w, g.shape[3]))  # [W, w_k]
        coords = depth_bin_coordinates(depth.detach(), depth_bins)
        lower = coords.floor().long().clamp(max=depth_bins - 1)
        upper = (lower + 1).clamp(max=depth_bins - 1)
        frac = coords - lower.to(coords.dtype)
        # Each pixel's two depth bins as rows of the [N * bins, F] table, with their weights.
        first_row = (torch.arange(n) * depth_bins)[:, None, None]
        self.register_buffer("bin_lower_row", (lower + first_row).reshape(-1))
        self.register_buffer("bin_upper_row", (upper + first_row).reshape(-1))
        self.register_buffer("bin_lower_weight", (1.0 - frac).reshape(-1, 1))
        self.register_buffer("bin_upper_weight", frac.reshape(-1, 1))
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
        n, h, w = self.initial_depth.shape
        sampled = []
        for k, g in enumerate(self.grids):
            ay, ax = getattr(self, f"interpolation_y{k}"), getattr(self, f"interpolation_x{k}")
            channels, rows, cols = g.shape[1:]
            # Along x in one product over every chart, channel and grid row: a batch of products
            # one grid row and C = 8 channels wide runs far below the matrix kernels' speed.
            along_x = torch.mm(g.reshape(-1, cols), ax.t()).view(n, channels, rows, w)
            sampled.append(torch.matmul(ay, along_x).permute(0, 2, 3, 1))  # [N, H, W, C]
        encoding = _BinInterpolation.apply(
            self.depth_encoding.reshape(-1, self.depth_encoding.shape[-1]),
            self.bin_lower_row, self.bin_upper_row, self.bin_lower_weight, self.bin_upper_weight,
        )  # fmt: skip
        return torch.cat(sampled, dim=-1).add_(encoding.reshape(n, h, w, -1))

    def forward(self) -> ChartState:
        features = self.features()
        n, h, w, f = features.shape
        mlp_out = blocked_mlp(features.reshape(-1, f), linear_layers(self.mlp), self.hidden_store)
        offset = self.deformation_radius * mlp_out.reshape(n, h, w)
        depth = self.initial_depth + offset / self.ray_norm
        return ChartState(depth=depth, confidence=1.0 + torch.exp(self.confidence_logit))


class _BinInterpolation(torch.autograd.Function):
    """rows [P, F] = w_lo table[lo] + w_hi table[hi], with the table's gradient by index_add
    (autograd's gather backward accumulates through a slower sorted scatter)."""

    @staticmethod
    def forward(ctx: Any, table: Tensor, lo: Tensor, hi: Tensor, w_lo: Tensor, w_hi: Tensor) -> Tensor:
        ctx.save_for_backward(lo, hi, w_lo, w_hi)
        ctx.rows = table.shape[0]
        out = table.index_select(0, lo).mul_(w_lo)
        return out.addcmul_(table.index_select(0, hi), w_hi)

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor | None, ...]:
        lo, hi, w_lo, w_hi = ctx.saved_tensors
        table = grad.new_zeros(ctx.rows, grad.shape[1])
        weighted = grad * w_lo
        table.index_add_(0, lo, weighted)
        table.index_add_(0, hi, torch.mul(grad, w_hi, out=weighted))
        return table, None, None, None, None


def _interpolation_matrix(size: int, cells: int) -> Tensor:
    """[size, cells] float32: bilinear weights of `cells` grid cells at `size` pixel centres.

    As grid_sample with align_corners False and border padding: pixel p sits at cell
    coordinate (p + 0.5) cells / size - 0.5, clamped to [0, cells - 1].
    """
    x = ((torch.arange(size, dtype=torch.float64) + 0.5) * cells / size - 0.5).clamp(0.0, cells - 1)
    lower = x.floor().long().clamp(max=cells - 1)
    upper = (lower + 1).clamp(max=cells - 1)
    frac = x - lower.double()
    weights = torch.zeros(size, cells, dtype=torch.float64)
    weights.scatter_add_(1, lower[:, None], (1.0 - frac)[:, None])
    weights.scatter_add_(1, upper[:, None], frac[:, None])
    return weights.float()
