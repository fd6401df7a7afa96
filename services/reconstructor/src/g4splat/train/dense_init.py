"""Initial points from the supervision depth maps, as MAtCha initialises its surfels from the
aligned charts rather than from the sparse structure-from-motion points.

With a handful of views, SfM leaves a few hundred points; surfels grown from them by
densification cover the surfaces late and unevenly. The chart (or plane-aware) depth already
covers every supervised pixel, so each of those pixels can seed one surfel facing its normal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from g4splat.render.views import TrainView


@dataclass(frozen=True)
class SeedPoints:
    """Points lifted from depth maps.

    Attributes:
        xyz: [N, 3] world positions.
        rgb: [N, 3] colours in [0, 1].
        normals: [N, 3] unit world normals, facing the camera that saw the point.
    """

    xyz: np.ndarray
    rgb: np.ndarray
    normals: np.ndarray

    def __len__(self) -> int:
        return len(self.xyz)

    def __add__(self, other: SeedPoints) -> SeedPoints:
        return SeedPoints(
            np.concatenate([self.xyz, other.xyz]),
            np.concatenate([self.rgb, other.rgb]),
            np.concatenate([self.normals, other.normals]),
        )


def _valid_pixels(view: TrainView) -> np.ndarray:
    depth = view.depth.detach().cpu().numpy().astype(np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    if view.supervision_mask is not None:
        valid &= view.supervision_mask.detach().cpu().numpy().astype(bool)
    if view.normals is not None:
        normals = np.nan_to_num(view.normals.detach().cpu().numpy(), nan=0.0)
        valid &= np.linalg.norm(normals, axis=-1) > 0.5
    return valid


def supervision_points(views: Sequence[TrainView], count: int, *, seed: int) -> SeedPoints:
    """About `count` points drawn evenly over the supervised pixels of the views.

    Args:
        views: training views; only those with `depth` and `normals` contribute.
        count: target total; every supervised pixel is used when there are fewer.
        seed: seeds the draw.
    Returns:
        SeedPoints (empty arrays when no view carries structure supervision).
    """
    rng = np.random.default_rng(seed)
    supervised = [v for v in views if v.depth is not None and v.normals is not None]
    masks = [_valid_pixels(v) for v in supervised]
    total = sum(int(m.sum()) for m in masks)
    xyz, rgb, normals = [], [], []
    for view, mask in zip(supervised, masks, strict=True):
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            continue
        if total > count:
            keep = rng.random(len(rows)) < count / total
            rows, cols = rows[keep], cols[keep]
        depth = view.depth.detach().cpu().numpy().astype(np.float64)
        world = view.camera.unproject_depth(np.where(mask, depth, 0.0))[rows, cols]
        n_cam = view.normals.detach().cpu().numpy().astype(np.float64)[rows, cols]
        n_world = n_cam @ view.camera.R
        # Supervision normals may point either way along the surface; surfels face the viewer.
        towards = view.camera.center - world
        n_world *= np.where(np.einsum("ni,ni->n", n_world, towards) < 0, -1.0, 1.0)[:, None]
        xyz.append(world)
        rgb.append(view.image.detach().cpu().numpy().astype(np.float64)[rows, cols])
        normals.append(n_world / np.linalg.norm(n_world, axis=1, keepdims=True))
    if not xyz:
        empty = np.zeros((0, 3))
        return SeedPoints(empty, empty, empty)
    return SeedPoints(np.concatenate(xyz), np.clip(np.concatenate(rgb), 0.0, 1.0), np.concatenate(normals))


def views_without_points(views: Sequence[TrainView], points: np.ndarray, min_points: int) -> list[TrainView]:
    """The views in which fewer than `min_points` of the sparse points [N, 3] project (in front
    of the camera, inside the image): structure-from-motion gives them no surfel to start from."""
    bare = []
    for view in views:
        if len(points):
            uv, z = view.camera.project(points)
            inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < view.camera.width)
            inside &= (uv[:, 1] >= 0) & (uv[:, 1] < view.camera.height)
            count = int(inside.sum())
        else:
            count = 0
        if count < min_points:
            bare.append(view)
    return bare
