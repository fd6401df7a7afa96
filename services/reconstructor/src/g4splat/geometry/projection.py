"""Batched pinhole geometry in PyTorch: lift depth maps to world points, project points, sample maps.

Conventions as `g4splat_shared.camera`: OpenCV axes, world-to-camera [4, 4] extrinsics, pixel
centres at integer coordinates. Every function is differentiable in its float inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from g4splat_shared.camera import Camera
from torch import Tensor


def camera_tensors(cameras: Sequence[Camera], dtype: torch.dtype = torch.float32) -> tuple[Tensor, Tensor]:
    """(K [N, 3, 3], world_to_camera [N, 4, 4]) of `cameras`."""
    K = torch.from_numpy(np.stack([c.K for c in cameras])).to(dtype)
    w2c = torch.from_numpy(np.stack([c.world_to_camera for c in cameras])).to(dtype)
    return K, w2c


def pixel_grid(
    height: int, width: int, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
) -> Tensor:
    """[H, W, 2] (u, v) pixel-centre coordinates."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype, device=device),
        torch.arange(width, dtype=dtype, device=device),
        indexing="ij",
    )
    return torch.stack([u, v], dim=-1)


def backproject(depth: Tensor, K: Tensor, world_to_camera: Tensor) -> Tensor:
    """World points of z-depth maps.

    Args:
        depth: [N, H, W] camera z per pixel.
        K: [N, 3, 3]; world_to_camera: [N, 4, 4].
    Returns:
        [N, H, W, 3] world points (meaningless where depth <= 0 or is NaN).
    """
    n, h, w = depth.shape
    uv = pixel_grid(h, w, depth.dtype, depth.device)
    pix = torch.cat([uv, torch.ones_like(uv[..., :1])], dim=-1)  # [H, W, 3]
    rays = torch.einsum("nij,hwj->nhwi", torch.linalg.inv(K.to(depth)), pix)
    cam = rays * depth[..., None]
    R = world_to_camera[:, :3, :3].to(depth)
    t = world_to_camera[:, :3, 3].to(depth)
    return torch.einsum("nji,nhwj->nhwi", R, cam - t[:, None, None, :])


def project(points: Tensor, K: Tensor, world_to_camera: Tensor) -> tuple[Tensor, Tensor]:
    """Project world points into one camera.

    Args:
        points: [..., 3] world points.
        K: [3, 3]; world_to_camera: [4, 4].
    Returns:
        uv: [..., 2] pixel coordinates (garbage where z <= 0); z: [...] camera depth.
    """
    R = world_to_camera[:3, :3].to(points)
    t = world_to_camera[:3, 3].to(points)
    cam = points @ R.T + t
    z = cam[..., 2]
    safe_z = torch.where(z.abs() > 1e-12, z, torch.full_like(z, 1e-12))
    K = K.to(points)
    u = K[0, 0] * cam[..., 0] / safe_z + K[0, 1] * cam[..., 1] / safe_z + K[0, 2]
    v = K[1, 1] * cam[..., 1] / safe_z + K[1, 2]
    return torch.stack([u, v], dim=-1), z


def inside_image(uv: Tensor, height: int, width: int) -> Tensor:
    """[...] bool: pixel coordinates within the image (pixel centres span [0, W-1] x [0, H-1])."""
    u, v = uv[..., 0], uv[..., 1]
    return (u >= -0.5) & (u <= width - 0.5) & (v >= -0.5) & (v <= height - 0.5)


def to_grid(uv: Tensor, height: int, width: int) -> Tensor:
    """Pixel coordinates [..., 2] to grid_sample's [-1, 1] range (align_corners=False)."""
    x = (uv[..., 0] + 0.5) / width * 2.0 - 1.0
    y = (uv[..., 1] + 0.5) / height * 2.0 - 1.0
    return torch.stack([x, y], dim=-1)


def sample_map(values: Tensor, uv: Tensor, mode: str = "bilinear") -> Tensor:
    """Sample maps at pixel coordinates.

    Args:
        values: [C, H, W] or [H, W].
        uv: [..., 2] pixel coordinates.
        mode: 'bilinear' or 'nearest'; outside the image the result is 0 (test with `inside_image`).
    Returns:
        [C, ...] or [...] samples.
    """
    squeeze = values.dim() == 2
    maps = values[None] if squeeze else values
    c, h, w = maps.shape
    grid = to_grid(uv.reshape(1, -1, 1, 2), h, w).to(maps)
    out = F.grid_sample(maps[None], grid, mode=mode, padding_mode="zeros", align_corners=False)
    out = out.reshape(c, *uv.shape[:-1])
    return out[0] if squeeze else out
