"""The visibility grid: which voxels of the scene at least one training view has seen.

G4Splat (Sec. 3.3) marks a voxel visible when its centre lies in front of the observed surface
of some training view; everything behind surfaces or outside every frustum is unseen. Novel
views then keep only pixels whose rays pass through visible voxels (`visibility_mask`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from g4splat_shared.atomic import atomic_write_with
from g4splat_shared.camera import Camera

from g4splat.generative.config import GenerativeConfig


@dataclass(frozen=True)
class VisibilityGrid:
    """A cubic-voxel occupancy of what the training views saw.

    Attributes:
        origin: [3] world position of the corner of voxel (0, 0, 0).
        voxel_size: side of every voxel, world units.
        visible: [X, Y, Z] bool, voxel (i, j, k) spans origin + [i, j, k] * voxel_size to
            origin + [i + 1, j + 1, k + 1] * voxel_size.
    """

    origin: np.ndarray
    voxel_size: float
    visible: np.ndarray

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        visible = np.asarray(self.visible, dtype=bool)
        if origin.shape != (3,):
            raise ValueError(f"origin must be [3], got {origin.shape}")
        if visible.ndim != 3:
            raise ValueError(f"visible must be [X, Y, Z], got {visible.shape}")
        if not self.voxel_size > 0:
            raise ValueError(f"voxel_size must be positive, got {self.voxel_size}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "visible", visible)
        object.__setattr__(self, "voxel_size", float(self.voxel_size))

    @property
    def shape(self) -> tuple[int, int, int]:
        x, y, z = self.visible.shape
        return int(x), int(y), int(z)

    def centres(self) -> np.ndarray:
        """[X*Y*Z, 3] voxel centres, in the C order of `visible.reshape(-1)`."""
        return voxel_centres(self.origin, self.voxel_size, self.shape)

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """Visibility of the voxel each point falls in (its nearest voxel centre).

        Args:
            points: [N, 3] world points.
        Returns:
            [N] bool; False outside the grid and for non-finite points.
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must be [N, 3], got {pts.shape}")
        with np.errstate(invalid="ignore"):
            cell = np.floor((pts - self.origin) / self.voxel_size)
        dims = np.asarray(self.shape)
        inside = np.all(np.isfinite(cell) & (cell >= 0) & (cell < dims), axis=1)
        out = np.zeros(len(pts), dtype=bool)
        idx = cell[inside].astype(np.int64)
        out[inside] = self.visible[idx[:, 0], idx[:, 1], idx[:, 2]]
        return out

    def save(self, path: Path) -> Path:
        """Write the grid to `path` (.npz, bits packed), atomically; returns the path."""
        packed = np.packbits(self.visible.reshape(-1))

        def write(tmp: str) -> None:
            np.savez_compressed(
                tmp,
                origin=self.origin,
                voxel_size=np.float64(self.voxel_size),
                shape=np.asarray(self.shape, dtype=np.int64),
                visible_bits=packed,
            )

        return atomic_write_with(path, write)

    @classmethod
    def load(cls, path: Path) -> VisibilityGrid:
        """Read a grid written by `save`."""
        with np.load(Path(path)) as data:
            shape = tuple(int(s) for s in data["shape"])
            count = int(np.prod(shape))
            visible = np.unpackbits(data["visible_bits"], count=count).astype(bool).reshape(shape)
            return cls(origin=data["origin"], voxel_size=float(data["voxel_size"]), visible=visible)


def voxel_centres(origin: np.ndarray, voxel_size: float, shape: tuple[int, int, int]) -> np.ndarray:
    """[X*Y*Z, 3] centres of a grid's voxels in C order."""
    axes = [np.arange(n, dtype=np.float64) for n in shape]
    ii, jj, kk = np.meshgrid(*axes, indexing="ij")
    idx = np.stack([ii.reshape(-1), jj.reshape(-1), kk.reshape(-1)], axis=1)
    return np.asarray(origin, dtype=np.float64) + (idx + 0.5) * voxel_size


def scene_bounds(
    depths: Sequence[np.ndarray], cameras: Sequence[Camera], margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of the observed surface points and the camera centres.

    Args:
        depths: per view [H, W] z-depth; NaN, inf and <= 0 are invalid.
        cameras: the views' cameras, same order.
        margin: padding on each side, as a fraction of the extent along that axis.
    Returns:
        (lo, hi): [3] each, lo <= hi (equal on an axis nothing extends along).
    """
    _check_views(depths, cameras)
    lows, highs = [], []
    for depth, camera in zip(depths, cameras, strict=True):
        d = np.asarray(depth, dtype=np.float64)
        valid = np.isfinite(d) & (d > 0)
        if valid.any():
            pts = camera.unproject_depth(np.where(valid, d, 0.0))[valid]
            lows.append(pts.min(axis=0))
            highs.append(pts.max(axis=0))
        lows.append(camera.center)
        highs.append(camera.center)
    lo = np.min(np.stack(lows), axis=0)
    hi = np.max(np.stack(highs), axis=0)
    extent = hi - lo
    longest = float(extent.max())
    if longest <= 0:
        raise ValueError("the training views observe no extent: no valid depth and one camera position")
    return lo - margin * extent, hi + margin * extent


def grid_shape(extent: np.ndarray, resolution: int, max_voxels: int) -> tuple[float, tuple[int, int, int]]:
    """Voxel size and [X, Y, Z] of cubic voxels covering `extent` ([3]).

    The longest side gets `resolution` voxels; the resolution shrinks until X*Y*Z <= max_voxels.
    """
    longest = float(np.max(extent))
    res = int(resolution)
    while True:
        size = longest / res
        # The tolerance keeps the longest side at exactly `res` despite rounding.
        dims = tuple(max(1, math.ceil(e / size - 1e-9)) for e in extent)
        if math.prod(dims) <= max_voxels or res == 1:
            return size, (int(dims[0]), int(dims[1]), int(dims[2]))
        res = min(res - 1, int(res * (max_voxels / math.prod(dims)) ** (1.0 / 3.0)))
        res = max(res, 1)


def build_visibility_grid(
    depths: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    config: GenerativeConfig,
    *,
    device: str = "cpu",
    chunk_elements: int = 1 << 22,
) -> VisibilityGrid:
    """Voxel grid over the scene, visible where some training view saw free space.

    A voxel is visible when, in at least one view, its centre projects inside the image
    (nearest pixel) with 0 < z <= depth at that pixel; pixels with invalid depth see nothing.

    Args:
        depths: per view [H, W] z-depth (views may differ in size); NaN or <= 0 invalid.
        cameras: the views' cameras, same order.
        config: grid_resolution, max_grid_voxels and grid_margin are used.
        device: torch device of the computation.
        chunk_elements: voxels x views evaluated at once (bounds memory).
    Returns:
        The grid, bounds from `scene_bounds`.
    """
    lo, hi = scene_bounds(depths, cameras, config.grid_margin)
    voxel_size, shape = grid_shape(hi - lo, config.grid_resolution, config.max_grid_voxels)
    dev = torch.device(device)
    views = _stack_views(depths, cameras, dev)
    n_voxels = math.prod(shape)
    chunk = max(1, chunk_elements // len(cameras))
    visible = torch.zeros(n_voxels, dtype=torch.bool, device=dev)
    dims = torch.tensor(shape, device=dev)
    strides = torch.tensor([shape[1] * shape[2], shape[2], 1], device=dev)
    origin = torch.as_tensor(lo, dtype=torch.float64, device=dev)
    for start in range(0, n_voxels, chunk):
        flat = torch.arange(start, min(start + chunk, n_voxels), device=dev)
        idx = (flat[:, None] // strides) % dims
        centres = origin + (idx.to(torch.float64) + 0.5) * voxel_size
        visible[start : start + len(flat)] = _seen_by_any(centres, views)
    return VisibilityGrid(origin=lo, voxel_size=voxel_size, visible=visible.reshape(shape).cpu().numpy())


@dataclass(frozen=True)
class _Views:
    """Training views as tensors; depths of all views flattened into one buffer."""

    K: torch.Tensor  # [V, 3, 3]
    R: torch.Tensor  # [V, 3, 3]
    t: torch.Tensor  # [V, 3]
    width: torch.Tensor  # [V]
    height: torch.Tensor  # [V]
    offset: torch.Tensor  # [V] start of each view's depth in `depth`
    depth: torch.Tensor  # [sum H*W] z-depth, 0 where invalid


def _stack_views(depths: Sequence[np.ndarray], cameras: Sequence[Camera], dev: torch.device) -> _Views:
    _check_views(depths, cameras)
    flat, offsets, start = [], [], 0
    for depth in depths:
        d = np.asarray(depth, dtype=np.float64)
        flat.append(np.where(np.isfinite(d) & (d > 0), d, 0.0).reshape(-1))
        offsets.append(start)
        start += d.size
    f64 = torch.float64
    return _Views(
        K=torch.as_tensor(np.stack([c.K for c in cameras]), dtype=f64, device=dev),
        R=torch.as_tensor(np.stack([c.R for c in cameras]), dtype=f64, device=dev),
        t=torch.as_tensor(np.stack([c.t for c in cameras]), dtype=f64, device=dev),
        width=torch.tensor([c.width for c in cameras], device=dev),
        height=torch.tensor([c.height for c in cameras], device=dev),
        offset=torch.tensor(offsets, device=dev),
        depth=torch.as_tensor(np.concatenate(flat), dtype=f64, device=dev),
    )


def _seen_by_any(points: torch.Tensor, views: _Views) -> torch.Tensor:
    """[C] bool: points ([C, 3]) in front of the observed surface of at least one view."""
    cam = torch.einsum("vij,cj->vci", views.R, points) + views.t[:, None, :]  # [V, C, 3]
    z = cam[..., 2]
    pix = torch.einsum("vij,vcj->vci", views.K, cam)
    in_front = z > 0
    safe_z = torch.where(in_front, z, torch.ones_like(z))
    u = torch.round(pix[..., 0] / safe_z).to(torch.int64)
    v = torch.round(pix[..., 1] / safe_z).to(torch.int64)
    w, h = views.width[:, None], views.height[:, None]
    inside = in_front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    flat = views.offset[:, None] + torch.where(inside, v * w + u, torch.zeros_like(u))
    surface = views.depth[flat]
    return (inside & (surface > 0) & (z <= surface)).any(dim=0)


def _check_views(depths: Sequence[np.ndarray], cameras: Sequence[Camera]) -> None:
    if len(depths) != len(cameras) or not cameras:
        raise ValueError(f"need one depth per camera and at least one view, got {len(depths)} and {len(cameras)}")
    for depth, camera in zip(depths, cameras, strict=True):
        if np.shape(depth) != (camera.height, camera.width):
            raise ValueError(
                f"depth of {camera.name or 'a view'} must be [{camera.height}, {camera.width}], got {np.shape(depth)}"
            )
