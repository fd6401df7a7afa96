"""Normals from a depth map by finite differences (2DGS `depth_to_normal`, camera frame)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor


def unproject_depth(depth: Tensor, K: Tensor) -> Tensor:
    """Camera-frame points of a z-depth map.

    Args:
        depth: [H, W, 1] camera z per pixel.
        K: [3, 3] intrinsics (pixel centres at integer coordinates).
    Returns:
        [H, W, 3] points depth * K^-1 (x, y, 1).
    """
    height, width = depth.shape[:2]
    ys, xs = torch.meshgrid(
        torch.arange(height, dtype=depth.dtype, device=depth.device),
        torch.arange(width, dtype=depth.dtype, device=depth.device),
        indexing="ij",
    )
    pixels = torch.stack([xs, ys, torch.ones_like(xs)], dim=-1)  # [H, W, 3]
    rays = pixels @ torch.linalg.inv(K.to(depth.dtype)).T
    return rays * depth


def normals_from_depth(depth: Tensor, K: Tensor) -> Tensor:
    """Unit normals of the surface a depth map describes, facing the camera.

    Central differences of the unprojected points: n = normalize(dP/dy x dP/dx), which points
    towards the camera for OpenCV axes. Differentiable.

    Args:
        depth: [H, W, 1] camera z per pixel (e.g. `RasterOutput.depth_expected`).
        K: [3, 3] intrinsics.
    Returns:
        [H, W, 3] camera-frame unit normals; 0 on the one-pixel border and where the two
        differences are parallel.
    """
    points = unproject_depth(depth, K)
    d_y = points[2:, 1:-1] - points[:-2, 1:-1]
    d_x = points[1:-1, 2:] - points[1:-1, :-2]
    normals = F.normalize(torch.linalg.cross(d_y, d_x, dim=-1), dim=-1)
    return F.pad(normals.permute(2, 0, 1), (1, 1, 1, 1), value=0.0).permute(1, 2, 0)
