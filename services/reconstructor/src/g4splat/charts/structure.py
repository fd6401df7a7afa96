"""Normals and curvature of all charts at once.

The same formulas as `g4splat.geometry.depth` (`normals_from_depth`, `mean_curvature`), which
work on one [H, W] map, applied to a batch [N, H, W] with per-chart intrinsics in one pass: the
alignment evaluates them on every chart every iteration, and a loop over charts costs each of
their few dozen elementwise steps (and their backward) once per chart.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F


def chart_rays(height: int, width: int, K: Tensor) -> Tensor:
    """[N, H, W, 3] camera-frame directions with z = 1 through each pixel centre of each chart (K [N, 3, 3])."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=K.dtype, device=K.device),
        torch.arange(width, dtype=K.dtype, device=K.device),
        indexing="ij",
    )
    fx, skew, cx = (K[:, 0, i, None, None] for i in range(3))
    fy, cy = K[:, 1, 1, None, None], K[:, 1, 2, None, None]
    x = (u - cx - skew * (v - cy) / fy) / fx
    y = (v - cy) / fy
    return torch.stack([x, y, torch.ones_like(x)], dim=-1)


def _interior_valid(valid: Tensor) -> Tensor:
    """[N, H, W] bool: the pixel and its four neighbours valid, not on the border."""
    out = torch.zeros_like(valid)
    out[:, 1:-1, 1:-1] = (
        valid[:, 1:-1, 1:-1] & valid[:, 1:-1, 2:] & valid[:, 1:-1, :-2] & valid[:, 2:, 1:-1] & valid[:, :-2, 1:-1]
    )
    return out


def batched_normals(points: Tensor, rays: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Unit normals [N, H, W, 3] by central differences, facing the camera, 0 where undefined,
    and their validity [N, H, W] (as `normals_from_depth` per chart).

    Args:
        points: [N, H, W, 3] camera-frame points; rays: [N, H, W, 3] their pixels' rays;
        valid: [N, H, W] bool.
    """
    du = points[:, 1:-1, 2:] - points[:, 1:-1, :-2]
    dv = points[:, 2:, 1:-1] - points[:, :-2, 1:-1]
    inner = F.normalize(torch.linalg.cross(dv, du, dim=-1), dim=-1)
    normals = F.pad(inner, (0, 0, 1, 1, 1, 1), value=0.0)
    normals_valid = _interior_valid(valid)
    normals = torch.where(normals_valid[..., None], normals, torch.zeros_like(normals))
    away = (normals * rays).sum(dim=-1, keepdim=True) > 0
    return torch.where(away, -normals, normals), normals_valid


def batched_curvature(normals: Tensor, points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Curvature k1 + k2 [N, H, W] (0 where undefined) and its validity, as `mean_curvature` per chart.

    Args:
        normals: [N, H, W, 3] (normalised here); points: [N, H, W, 3]; valid: [N, H, W] bool.
    """
    n = F.normalize(normals, dim=-1)

    def central(t: Tensor) -> tuple[Tensor, Tensor]:
        return (t[:, 1:-1, 2:] - t[:, 1:-1, :-2]) / 2.0, (t[:, 2:, 1:-1] - t[:, :-2, 1:-1]) / 2.0

    pu, pv = central(points)
    nu, nv = central(n)
    g11, g12, g22 = (pu * pu).sum(-1), (pu * pv).sum(-1), (pv * pv).sum(-1)
    b11, b12 = (pu * nu).sum(-1), (pu * nv).sum(-1)
    b21, b22 = (pv * nu).sum(-1), (pv * nv).sum(-1)
    det = g11 * g22 - g12 * g12
    scale = (g11 * g22).clamp(min=1e-30)
    ok = det > 1e-6 * scale
    safe_det = torch.where(ok, det, torch.ones_like(det))
    inner = (g22 * b11 - g12 * (b12 + b21) + g11 * b22) / safe_det
    inner_valid = _interior_valid(valid)[:, 1:-1, 1:-1] & ok
    curvature = F.pad(torch.where(inner_valid, inner, torch.zeros_like(inner)), (1, 1, 1, 1), value=0.0)
    curvature_valid = torch.zeros_like(valid)
    curvature_valid[:, 1:-1, 1:-1] = inner_valid
    return curvature, curvature_valid
