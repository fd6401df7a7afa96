"""Surfaces from z-depth maps in the camera frame: rays, unprojection, normals, curvature.

OpenCV camera axes (x right, y down, z forward), pixel centres at integer coordinates,
intrinsics K [..., 3, 3] (skew allowed). Pure functions over torch tensors, differentiable; any
leading batch dimensions [...] (one map, or the N charts of an alignment in one pass) broadcast
with K's; shapes in each docstring. Used by training (the 2DGS and G4Splat losses), chart
alignment and the generative loops' new views.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F


def pixel_rays(height: int, width: int, K: Tensor) -> Tensor:
    """[..., H, W, 3] camera-frame directions with z = 1 through each pixel centre (OpenCV) of
    intrinsics K [..., 3, 3]."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=K.dtype, device=K.device),
        torch.arange(width, dtype=K.dtype, device=K.device),
        indexing="ij",
    )
    fx, skew, cx = (K[..., 0, i, None, None] for i in range(3))
    fy, cy = K[..., 1, 1, None, None], K[..., 1, 2, None, None]
    x = (u - cx - skew * (v - cy) / fy) / fx
    y = (v - cy) / fy
    return torch.stack([x, y, torch.ones_like(x)], dim=-1)


def face_camera(normals: Tensor, K: Tensor, rays: Tensor | None = None) -> Tensor:
    """Flip camera-frame normals [..., H, W, 3] so they face the camera of intrinsics K
    [..., 3, 3]; `rays` ([..., H, W, 3], `pixel_rays`) when the caller has them already."""
    if rays is None:
        rays = pixel_rays(normals.shape[-3], normals.shape[-2], K)
    away = (normals * rays.to(normals)).sum(dim=-1, keepdim=True) > 0
    return torch.where(away, -normals, normals)


def unproject_depth(depth: Tensor, K: Tensor) -> Tensor:
    """Camera-frame points [..., H, W, 3] of z-depth maps [..., H, W] with intrinsics K [..., 3, 3]."""
    return pixel_rays(depth.shape[-2], depth.shape[-1], K).to(depth) * depth[..., None]


def _central(t: Tensor) -> tuple[Tensor, Tensor]:
    """Central differences of [..., H, W, C] along u and v on the interior [..., H-2, W-2, C]."""
    return t[..., 1:-1, 2:, :] - t[..., 1:-1, :-2, :], t[..., 2:, 1:-1, :] - t[..., :-2, 1:-1, :]


def _pad_border(inner: Tensor) -> Tensor:
    """[..., H-2, W-2, C] -> [..., H, W, C] with zeros on the one-pixel border."""
    return F.pad(inner, (0, 0, 1, 1, 1, 1), value=0.0)


def interior_valid(valid: Tensor) -> Tensor:
    """[..., H, W] bool: the pixel and its four neighbours valid, not on the border."""
    v = valid.bool()
    out = torch.zeros_like(v)
    out[..., 1:-1, 1:-1] = v[..., 1:-1, 1:-1] & v[..., 1:-1, 2:] & v[..., 1:-1, :-2] & v[..., 2:, 1:-1] & v[..., :-2, 1:-1]
    return out


def surface_normals(points: Tensor) -> Tensor:
    """Unit normals of a grid of surface points by central differences (2DGS `depth_to_normal`).

    n = normalize(dP/dv x dP/du), which faces the camera for OpenCV axes where the surface is
    seen from the front; nothing is flipped, so the result stays a smooth function of the
    points (the 2DGS depth-normal consistency loss differentiates through it).

    Args:
        points: [..., H, W, 3] camera-frame points of the pixels.
    Returns:
        [..., H, W, 3] unit normals; 0 on the one-pixel border and where the differences are parallel.
    """
    du, dv = _central(points)
    return _pad_border(F.normalize(torch.linalg.cross(dv, du, dim=-1), dim=-1))


def normals_from_depth(depth: Tensor, K: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Camera-frame unit normals of z-depth maps by central differences (2DGS `depth_to_normal`).

    Args:
        depth: [..., H, W] z-depth; K: [..., 3, 3]; valid: [..., H, W] bool.
    Returns:
        normals [..., H, W, 3] facing the camera (0 where undefined), and their validity
        [..., H, W] (`interior_valid`).
    """
    rays = pixel_rays(depth.shape[-2], depth.shape[-1], K).to(depth)
    normals = surface_normals(rays * torch.where(valid, depth, torch.ones_like(depth))[..., None])
    normals_valid = interior_valid(valid)
    normals = torch.where(normals_valid[..., None], normals, torch.zeros_like(normals))
    return face_camera(normals, K, rays), normals_valid


def mean_curvature(normals: Tensor, points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Curvature k1 + k2 (twice the mean curvature, the surface divergence of the normal field).

    With J_P, J_N the [3, 2] central-difference Jacobians of points and unit normals along
    the image axes, the shape operator in pixel coordinates is W = (J_P^T J_P)^-1 J_P^T J_N and
    the result is trace(W). A sphere of radius r with normals facing out gives 2 / r, a plane 0.

    Args:
        normals: [..., H, W, 3] (normalised here).
        points: [..., H, W, 3] the surface points of the same pixels (any common frame).
        valid: [..., H, W] bool.
    Returns:
        curvature [..., H, W] in 1 / units of `points` (0 where undefined), and its validity
        [..., H, W] bool: the pixel and its four neighbours valid, not on the border.
    """
    pu, pv = (d / 2.0 for d in _central(points))
    nu, nv = (d / 2.0 for d in _central(F.normalize(normals, dim=-1)))
    g11, g12, g22 = (pu * pu).sum(-1), (pu * pv).sum(-1), (pv * pv).sum(-1)
    b11, b12 = (pu * nu).sum(-1), (pu * nv).sum(-1)
    b21, b22 = (pv * nu).sum(-1), (pv * nv).sum(-1)
    det = g11 * g22 - g12 * g12
    scale = (g11 * g22).clamp(min=1e-30)
    ok = det > 1e-6 * scale
    safe_det = torch.where(ok, det, torch.ones_like(det))
    inner = (g22 * b11 - g12 * (b12 + b21) + g11 * b22) / safe_det
    curvature_valid = interior_valid(valid)
    curvature_valid[..., 1:-1, 1:-1] &= ok
    inner = torch.where(curvature_valid[..., 1:-1, 1:-1], inner, torch.zeros_like(inner))
    return _pad_border(inner[..., None])[..., 0], curvature_valid
