"""Initial surfels from a coloured point cloud: one flat surfel per point, facing its normal."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from g4splat_shared.camera import Camera
from scipy.spatial import cKDTree

from g4splat.render.surfel_model import (
    SurfelModel,
    num_sh_coefficients,
    quaternion_from_z_to,
    rgb_to_sh_dc,
)

MIN_SQUARED_NEIGHBOUR_DISTANCE = 1e-7
"""Floor of the mean squared neighbour distance (3DGS's distCUDA2 clamp)."""


def neighbour_scales(points: np.ndarray, neighbours: int = 3) -> np.ndarray:
    """Per-point scale from its nearest neighbours, as 3DGS/2DGS initialise Gaussians.

    Args:
        points: [N, 3].
        neighbours: how many nearest other points to average over (3DGS: 3).
    Returns:
        [N] sqrt(mean squared distance to the `neighbours` nearest other points), at least
        sqrt(1e-7); with a single point, sqrt(1e-7).
    """
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    if n < 2:
        return np.full(n, np.sqrt(MIN_SQUARED_NEIGHBOUR_DISTANCE))
    k = min(neighbours, n - 1)
    dist, _ = cKDTree(points).query(points, k=k + 1)
    mean_sq = np.mean(np.square(dist[:, 1:]), axis=1)
    return np.sqrt(np.maximum(mean_sq, MIN_SQUARED_NEIGHBOUR_DISTANCE))


def _visible_from(points: np.ndarray, camera: Camera) -> np.ndarray:
    uv, z = camera.project(points)
    with np.errstate(invalid="ignore"):
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    return inside & (z > 0)


def estimate_normals(
    points: np.ndarray,
    *,
    neighbours: int = 16,
    cameras: Sequence[Camera] | None = None,
) -> np.ndarray:
    """Unit normals by PCA of each point's neighbourhood, oriented toward the cameras.

    Args:
        points: [N, 3], N >= 3.
        neighbours: neighbourhood size including the point itself.
        cameras: when given, each normal is flipped to face the cameras that see its point
            (by a majority of signs of n . (centre - p)); points no camera sees face the
            nearest camera centre.
    Returns:
        [N, 3] unit normals: the eigenvector of the smallest covariance eigenvalue.
    """
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    if n < 3:
        raise ValueError(f"need at least 3 points to estimate normals, got {n}")
    k = min(neighbours, n)
    _, idx = cKDTree(points).query(points, k=k)
    nbrs = points[idx]
    centred = nbrs - nbrs.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    if cameras:
        normals = _orient_toward_cameras(points, normals, cameras)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _orient_toward_cameras(points: np.ndarray, normals: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    centres = np.stack([cam.center for cam in cameras])
    votes = np.zeros(len(points))
    seen = np.zeros(len(points), dtype=bool)
    for cam in cameras:
        visible = _visible_from(points, cam)
        facing = np.einsum("ni,ni->n", normals, cam.center - points)
        votes += np.where(visible, np.sign(facing), 0.0)
        seen |= visible
    nearest = centres[np.argmin(np.linalg.norm(points[:, None] - centres[None], axis=-1), axis=1)]
    fallback = np.sign(np.einsum("ni,ni->n", normals, nearest - points))
    sign = np.where(seen & (votes != 0), np.sign(votes), fallback)
    sign[sign == 0] = 1.0
    return normals * sign[:, None]


def surfels_from_points(
    points: np.ndarray,
    colors: np.ndarray | None = None,
    normals: np.ndarray | None = None,
    *,
    cameras: Sequence[Camera] | None = None,
    sh_degree: int = 3,
    init_opacity: float = 0.1,
) -> SurfelModel:
    """One flat surfel per point (2DGS-style initialisation, but oriented by the normal).

    Args:
        points: [N, 3] world positions.
        colors: [N, 3] RGB in [0, 1] (uint8 0..255 is accepted); default mid grey.
        normals: [N, 3] world normals; estimated by `estimate_normals` when None.
        cameras: used to orient estimated normals.
        sh_degree: maximum SH degree of the model; the active degree starts at 0.
        init_opacity: opacity of every surfel (2DGS: 0.1).
    Returns:
        a SurfelModel whose surfel normals are the given normals, with both tangent scales
        = `neighbour_scales(points)`, SH DC from the colours and zero higher-order SH.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"points must be [N, 3] with N > 0, got {points.shape}")
    n = len(points)
    if colors is None:
        rgb = np.full((n, 3), 0.5)
    else:
        rgb = np.asarray(colors, dtype=np.float64)
        if rgb.shape != (n, 3):
            raise ValueError(f"colors must be [{n}, 3], got {rgb.shape}")
        if np.issubdtype(np.asarray(colors).dtype, np.integer):
            rgb = rgb / 255.0
    if normals is None:
        normals = estimate_normals(points, cameras=cameras)
    normals = np.asarray(normals, dtype=np.float64)
    if normals.shape != (n, 3):
        raise ValueError(f"normals must be [{n}, 3], got {normals.shape}")

    scales = neighbour_scales(points)
    k = num_sh_coefficients(sh_degree)
    logit = float(np.log(init_opacity / (1.0 - init_opacity)))
    return SurfelModel(
        means=torch.from_numpy(points).float(),
        quats=quaternion_from_z_to(torch.from_numpy(normals).float()),
        log_scales=torch.from_numpy(np.log(scales)).float()[:, None].repeat(1, 2),
        opacity_logits=torch.full((n,), logit),
        sh_dc=rgb_to_sh_dc(torch.from_numpy(rgb).float())[:, None, :],
        sh_rest=torch.zeros(n, k - 1, 3),
        max_sh_degree=sh_degree,
        active_sh_degree=0,
    )
