"""Surfaces from z-depth maps in the camera frame: rays, unprojection, normals, curvature.

OpenCV camera axes (x right, y down, z forward), pixel centres at integer coordinates,
intrinsics K [3, 3] (skew allowed). Pure functions over torch tensors, differentiable; shapes
in each docstring. Used by training (the 2DGS and G4Splat losses), chart alignment and the
generative loops' new views.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F


def pixel_rays(height: int, width: int, K: Tensor) -> Tensor:
    """[H, W, 3] camera-frame directions with z = 1 through each pixel centre (OpenCV)."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=K.dtype, device=K.device),
        torch.arange(width, dtype=K.dtype, device=K.device),
        indexing="ij",
    )
    x = (u - K[0, 2] - K[0, 1] * (v - K[1, 2]) / K[1, 1]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    return torch.stack([x, y, torch.ones_like(x)], dim=-1)


def face_camera(normals: Tensor, K: Tensor) -> Tensor:
    """Flip camera-frame normals [H, W, 3] so they face the camera of intrinsics K [3, 3]."""
    rays = pixel_rays(normals.shape[0], normals.shape[1], K).to(normals)
    away = (normals * rays).sum(dim=-1, keepdim=True) > 0
    return torch.where(away, -normals, normals)


def unproject_depth(depth: Tensor, K: Tensor) -> Tensor:
    """Camera-frame points [H, W, 3] of a z-depth map [H, W] with intrinsics K [3, 3]."""
    return pixel_rays(depth.shape[0], depth.shape[1], K).to(depth) * depth[..., None]


def surface_normals(points: Tensor) -> Tensor:
    """Unit normals of a grid of surface points by central differences (2DGS `depth_to_normal`).

    n = normalize(dP/dv x dP/du), which faces the camera for OpenCV axes where the surface is
    seen from the front; nothing is flipped, so the result stays a smooth function of the
    points (the 2DGS depth-normal consistency loss differentiates through it).

    Args:
        points: [H, W, 3] camera-frame points of the pixels.
    Returns:
        [H, W, 3] unit normals; 0 on the one-pixel border and where the differences are parallel.
    """
    du = points[1:-1, 2:] - points[1:-1, :-2]
    dv = points[2:, 1:-1] - points[:-2, 1:-1]
    inner = F.normalize(torch.linalg.cross(dv, du, dim=-1), dim=-1)
    return F.pad(inner.permute(2, 0, 1), (1, 1, 1, 1), value=0.0).permute(1, 2, 0)


def normals_from_depth(depth: Tensor, K: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Camera-frame unit normals of a z-depth map by central differences (2DGS `depth_to_normal`).

    Args:
        depth: [H, W] z-depth; K: [3, 3]; valid: [H, W] bool.
    Returns:
        normals [H, W, 3] facing the camera (0 where undefined), and their validity [H, W]:
        the pixel and its four neighbours valid, not on the border.
    """
    normals = surface_normals(unproject_depth(torch.where(valid, depth, torch.ones_like(depth)), K))
    v = valid.bool()
    normals_valid = torch.zeros_like(v)
    normals_valid[1:-1, 1:-1] = v[1:-1, 1:-1] & v[1:-1, 2:] & v[1:-1, :-2] & v[2:, 1:-1] & v[:-2, 1:-1]
    normals = torch.where(normals_valid[..., None], normals, torch.zeros_like(normals))
    return face_camera(normals, K), normals_valid


def mean_curvature(normals: Tensor, points: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Curvature k1 + k2 (twice the mean curvature, the surface divergence of the normal field).

    With J_P, J_N the [3, 2] central-difference Jacobians of points and unit normals along
    the image axes, the shape operator in pixel coordinates is W = (J_P^T J_P)^-1 J_P^T J_N and
    the result is trace(W). A sphere of radius r with normals facing out gives 2 / r, a plane 0.

    Args:
        normals: [H, W, 3] (normalised here).
        points: [H, W, 3] the surface points of the same pixels (any common frame).
        valid: [H, W] bool.
    Returns:
        curvature [H, W] in 1 / units of `points` (0 where undefined), and its validity
        [H, W] bool: the pixel and its four neighbours valid, not on the border.
    """
    n = F.normalize(normals, dim=-1)
    p = points

    def central(t: Tensor) -> tuple[Tensor, Tensor]:
        du = (t[1:-1, 2:] - t[1:-1, :-2]) / 2.0
        dv = (t[2:, 1:-1] - t[:-2, 1:-1]) / 2.0
        return du, dv

    pu, pv = central(p)
    nu, nv = central(n)
    g11, g12, g22 = (pu * pu).sum(-1), (pu * pv).sum(-1), (pv * pv).sum(-1)
    b11, b12 = (pu * nu).sum(-1), (pu * nv).sum(-1)
    b21, b22 = (pv * nu).sum(-1), (pv * nv).sum(-1)
    det = g11 * g22 - g12 * g12
    scale = (g11 * g22).clamp(min=1e-30)
    ok = det > 1e-6 * scale
    safe_det = torch.where(ok, det, torch.ones_like(det))
    inner = (g22 * b11 - g12 * (b12 + b21) + g11 * b22) / safe_det

    v = valid.bool()
    inner_valid = (
        v[1:-1, 1:-1] & v[1:-1, 2:] & v[1:-1, :-2] & v[2:, 1:-1] & v[:-2, 1:-1] & ok
    )
    curvature = torch.zeros(normals.shape[:2], dtype=normals.dtype, device=normals.device)
    curvature_valid = torch.zeros(normals.shape[:2], dtype=torch.bool, device=normals.device)
    curvature[1:-1, 1:-1] = torch.where(inner_valid, inner, torch.zeros_like(inner))
    curvature_valid[1:-1, 1:-1] = inner_valid
    return curvature, curvature_valid
