"""Which pixels of a rendered novel view the training views have seen (kept), and which to inpaint.

A pixel is seen when its whole ray, from the camera centre to the rendered surface, runs
through voxels of the visibility grid (G4Splat Sec. 3.3): a ray that crosses unseen space may
end on a surface the render only hallucinates, or miss one that nobody observed.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from g4splat_shared.camera import Camera

from g4splat.generative.config import GenerativeConfig
from g4splat.generative.visibility_grid import VisibilityGrid


def alpha_mask(alpha: np.ndarray, config: GenerativeConfig) -> np.ndarray:
    """[H, W] bool, True where the rendered alpha ([H, W]) exceeds `config.alpha_threshold`.

    The mask of the `gp` and `pm_gp` rows, which inpaint wherever the render is transparent.
    """
    a = np.asarray(alpha, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"alpha must be [H, W], got {a.shape}")
    return np.nan_to_num(a, nan=0.0) > config.alpha_threshold


def ray_sample_count(grid: VisibilityGrid, camera: Camera, depth: np.ndarray) -> int:
    """Samples per ray Q: the longest valid ray ([H, W] z-depth) over the voxel size, at least 1.

    Every ray gets the same Q (as the released code), so samples sit about a voxel apart on
    the longest ray and closer on shorter ones.
    """
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        return 1
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    pix = np.stack([u, v, np.ones_like(u)], axis=-1).astype(np.float64)
    scale = np.linalg.norm(pix @ np.linalg.inv(camera.K).T, axis=-1)
    longest = float(np.max(d[valid] * scale[valid]))
    return max(1, math.ceil(longest / grid.voxel_size))


def visibility_mask(
    grid: VisibilityGrid,
    camera: Camera,
    depth: np.ndarray,
    alpha: np.ndarray,
    config: GenerativeConfig,
    *,
    device: str = "cpu",
    chunk_elements: int = 1 << 22,
) -> np.ndarray:
    """Seen pixels of a rendered view.

    Each pixel's ray from the camera centre to the surface point at z-depth `depth` (ray
    length depth * |K^-1 [u, v, 1]|) is sampled at fractions (i + 0.5) / Q, i < Q, Q from
    `ray_sample_count`; the last `config.drop_last_samples` samples are not tested, because
    they fall in the surface's own voxel, which the training views may have seen only from
    its far side.

    Args:
        grid: the training views' visibility grid.
        camera: the rendered view's camera.
        depth: [H, W] rendered z-depth; NaN, inf or <= 0 mark pixels without a surface.
        alpha: [H, W] rendered opacity.
        config: drop_last_samples and alpha_threshold are used.
        device: torch device of the computation.
        chunk_elements: pixels x samples evaluated at once (bounds memory).
    Returns:
        [H, W] bool, True = seen (kept): depth valid, alpha > alpha_threshold and every tested
        sample's nearest voxel visible.
    """
    shape = (camera.height, camera.width)
    d = np.asarray(depth, dtype=np.float64)
    if d.shape != shape or np.shape(alpha) != shape:
        raise ValueError(f"depth and alpha must be {list(shape)}, got {list(d.shape)} and {list(np.shape(alpha))}")
    valid = np.isfinite(d) & (d > 0)
    keep = valid & alpha_mask(alpha, config)
    q = ray_sample_count(grid, camera, d)
    tested = q - config.drop_last_samples
    if tested <= 0 or not keep.any():
        return keep

    dev = torch.device(device)
    f64 = torch.float64
    fractions = (torch.arange(tested, dtype=f64, device=dev) + 0.5) / q  # [S]
    origin = torch.as_tensor(camera.center, dtype=f64, device=dev)
    _, dirs = camera.pixel_rays()
    dirs_t = torch.as_tensor(dirs, dtype=f64, device=dev)  # [H, W, 3], camera z = 1
    depth_t = torch.as_tensor(np.where(valid, d, 0.0), dtype=f64, device=dev)
    volume = _GridTensors.of(grid, dev)
    out = torch.as_tensor(keep, device=dev).clone()
    rows = max(1, chunk_elements // (camera.width * tested))
    for r0 in range(0, camera.height, rows):
        r1 = min(r0 + rows, camera.height)
        ends = dirs_t[r0:r1] * depth_t[r0:r1, :, None]  # [h, W, 3] surface minus origin
        samples = origin + ends[:, :, None, :] * fractions[:, None]  # [h, W, S, 3]
        out[r0:r1] &= volume.lookup(samples).all(dim=-1)
    return out.cpu().numpy()


class _GridTensors:
    """The grid on a torch device, for nearest-voxel lookups of sample batches."""

    def __init__(self, origin: torch.Tensor, voxel_size: float, visible: torch.Tensor) -> None:
        self.origin = origin
        self.voxel_size = voxel_size
        self.visible = visible.reshape(-1)
        self.dims = torch.tensor(visible.shape, device=visible.device)
        self.strides = torch.tensor([visible.shape[1] * visible.shape[2], visible.shape[2], 1], device=visible.device)

    @classmethod
    def of(cls, grid: VisibilityGrid, dev: torch.device) -> _GridTensors:
        return cls(
            torch.as_tensor(grid.origin, dtype=torch.float64, device=dev),
            grid.voxel_size,
            torch.as_tensor(grid.visible, device=dev),
        )

    def lookup(self, points: torch.Tensor) -> torch.Tensor:
        """[..., 3] world points -> [...] bool; False outside the grid."""
        cell = torch.floor((points - self.origin) / self.voxel_size).to(torch.int64)
        inside = ((cell >= 0) & (cell < self.dims)).all(dim=-1)
        flat = (torch.where(inside[..., None], cell, torch.zeros_like(cell)) * self.strides).sum(dim=-1)
        return inside & self.visible[flat]
