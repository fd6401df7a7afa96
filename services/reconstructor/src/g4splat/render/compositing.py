"""What a compositor returns: the per-pixel sums of `semantics.md` before normalisation."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor


@dataclass(frozen=True)
class Composited:
    """Per-pixel results of compositing one view (every tensor differentiable).

    Attributes:
        channels: [H, W, C] sum of w_i c_i over the composited channels (no background).
        alpha: [H, W, 1] accumulated opacity 1 - T_final.
        depth_sum: [H, W, 1] sum of w_i z_i (pair depths, camera z).
        depth_median: [H, W, 1] median depth, 0 where transmittance never reaches the median level.
        distortion: [H, W, 1] sum_{i<j} w_i w_j (z_i - z_j)^2.
    """

    channels: Tensor
    alpha: Tensor
    depth_sum: Tensor
    depth_median: Tensor
    distortion: Tensor
