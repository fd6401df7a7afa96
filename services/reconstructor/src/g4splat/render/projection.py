"""Per-surfel projection for 2DGS: ray transforms, projected centres, normals, pixel bounds.

Plain differentiable PyTorch, shared by the `torch` and `cpu` backends (see `semantics.md`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class ProjectedSurfels:
    """Surfels as one camera sees them.

    Attributes:
        transforms: [N, 3, 3] ray transforms M = K [s_u t_u, s_v t_v, p_c] (camera frame); rows
            (m_u, m_v, m_w). Differentiable.
        means2d: [N, 2] projected centres in pixels (the low-pass filter centre). Differentiable.
        depths: [N] camera z of the centres. Differentiable.
        normals: [N, 3] unit normals in the camera frame, facing the camera. Differentiable.
        rects: [N, 4] int32 pixel box (x0, y0, x1, y1), inclusive, inside the image; culled
            surfels have (0, 0, -1, -1).
        radii: [N] int32 screen radius in pixels, 0 where culled.
    """

    transforms: Tensor
    means2d: Tensor
    depths: Tensor
    normals: Tensor
    rects: Tensor
    radii: Tensor

    @property
    def visible(self) -> Tensor:
        """[N] bool: the surfel touches at least one pixel."""
        return self.radii > 0


def quats_to_rotmats(quats: Tensor) -> Tensor:
    """Rotation matrices from quaternions.

    Args:
        quats: [N, 4] (w, x, y, z), any non-zero norm.
    Returns:
        [N, 3, 3] rotations; column k is the k-th local axis in world coordinates.
    """
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    rows = (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (3, 3))


def cutoff_radius_sq(opacities: Tensor, alpha_min: float) -> Tensor:
    """r^2 such that opacity * exp(-rho / 2) >= alpha_min iff rho <= r^2.

    Args:
        opacities: [N] in (0, 1).
    Returns:
        [N] r^2 = 2 ln(opacity / alpha_min); negative where the surfel can never reach alpha_min.
    """
    return 2.0 * torch.log(opacities / alpha_min)


def project_surfels(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    opacities: Tensor,
    world_to_camera: Tensor,
    K: Tensor,
    width: int,
    height: int,
    *,
    near: float,
    far: float,
    alpha_min: float,
    lowpass_radius_px: float,
    screen_offset: Tensor | None = None,
) -> ProjectedSurfels:
    """Project 2D Gaussian surfels into one pinhole camera (2DGS, Huang et al. 2024, Sec. 4).

    Args:
        means: [N, 3] world centres.
        quats: [N, 4] (w, x, y, z) rotations, not necessarily normalised.
        scales: [N, 2] positive scales along the two tangent axes.
        opacities: [N] in (0, 1); only used (without gradient) for the coverage boxes.
        world_to_camera: [4, 4] rigid transform, OpenCV axes.
        K: [3, 3] intrinsics in pixels (pixel centres at integer coordinates).
        width, height: image size in pixels.
        near, far: centre depths outside (near, far) are culled.
        alpha_min: pairs below this alpha are skipped; sets the coverage radius.
        lowpass_radius_px: standard deviation of the screen-space low-pass filter, pixels.
        screen_offset: [N, 2] pixel shift of each surfel's image at fixed depth (through the centre
            column of M), normally zeros that require grad: its gradient is the densification
            signal (see `semantics.md`).
    Returns:
        ProjectedSurfels.
    """
    R_cw = world_to_camera[:3, :3]
    t_cw = world_to_camera[:3, 3]
    centres = means @ R_cw.T + t_cw  # [N, 3]
    axes = R_cw @ quats_to_rotmats(quats)  # [N, 3, 3] local axes in the camera frame
    tangents = axes[:, :, :2] * scales[:, None, :]  # [N, 3, 2]
    depths = centres[:, 2]
    centre_column = centres @ K.T  # [N, 3] = z * (mu_x, mu_y, 1)
    means2d = centre_column[:, :2] / centre_column[:, 2:3]
    if screen_offset is not None:
        # Shifts the ray transform only, not the low-pass centre, as 2DGS and gsplat do.
        shift = torch.cat([depths[:, None] * screen_offset, torch.zeros_like(depths[:, None])], dim=-1)
        centre_column = centre_column + shift
    transforms = torch.cat([K @ tangents, centre_column[:, :, None]], dim=-1)  # [N, 3, 3]

    normals = axes[:, :, 2]
    facing = torch.where((normals * centres).sum(-1, keepdim=True) > 0, -1.0, 1.0).to(normals.dtype)
    normals = normals * facing

    rects, radii = _coverage(
        transforms.detach(),
        means2d.detach(),
        depths.detach(),
        opacities.detach(),
        width,
        height,
        near=near,
        far=far,
        alpha_min=alpha_min,
        lowpass_radius_px=lowpass_radius_px,
    )
    return ProjectedSurfels(transforms, means2d, depths, normals, rects, radii)


@torch.no_grad()
def _coverage(
    transforms: Tensor,
    means2d: Tensor,
    depths: Tensor,
    opacities: Tensor,
    width: int,
    height: int,
    *,
    near: float,
    far: float,
    alpha_min: float,
    lowpass_radius_px: float,
) -> tuple[Tensor, Tensor]:
    """Pixel boxes outside which a surfel's alpha is below `alpha_min` (see `semantics.md`).

    Returns:
        rects [N, 4] int32 (x0, y0, x1, y1) inclusive, (0, 0, -1, -1) where culled;
        radii [N] int32.
    """
    # float64: the dual conic subtracts nearly equal terms for small, distant surfels.
    M = transforms.double()
    mu = means2d.double()
    r_sq = cutoff_radius_sq(opacities.double(), alpha_min)
    r_sq_safe = r_sq.clamp_min(1e-12)

    m_u, m_v, m_w = M[:, 0], M[:, 1], M[:, 2]

    def dual(a: Tensor, b: Tensor) -> Tensor:
        # Entry of M diag(1, 1, -1/r^2) M^T for rows a and b.
        return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] - a[:, 2] * b[:, 2] / r_sq_safe

    c22 = dual(m_w, m_w)
    is_ellipse = c22 < 0
    c22_safe = torch.where(is_ellipse, c22, torch.full_like(c22, -1.0))
    box_cx = dual(m_u, m_w) / c22_safe
    box_cy = dual(m_v, m_w) / c22_safe
    half_x = (box_cx * box_cx - dual(m_u, m_u) / c22_safe).clamp_min(0.0).sqrt()
    half_y = (box_cy * box_cy - dual(m_v, m_v) / c22_safe).clamp_min(0.0).sqrt()

    lowpass = r_sq_safe.sqrt() * lowpass_radius_px
    x_lo = torch.minimum(box_cx - half_x, mu[:, 0] - lowpass)
    x_hi = torch.maximum(box_cx + half_x, mu[:, 0] + lowpass)
    y_lo = torch.minimum(box_cy - half_y, mu[:, 1] - lowpass)
    y_hi = torch.maximum(box_cy + half_y, mu[:, 1] + lowpass)
    whole = ~is_ellipse
    x_lo = torch.where(whole, torch.zeros_like(x_lo), x_lo)
    y_lo = torch.where(whole, torch.zeros_like(y_lo), y_lo)
    x_hi = torch.where(whole, torch.full_like(x_hi, width - 1), x_hi)
    y_hi = torch.where(whole, torch.full_like(y_hi, height - 1), y_hi)

    x0 = x_lo.clamp(-1.0, width).floor().clamp_min(0)
    y0 = y_lo.clamp(-1.0, height).floor().clamp_min(0)
    x1 = x_hi.clamp(-1.0, width).ceil().clamp_max(width - 1)
    y1 = y_hi.clamp(-1.0, height).ceil().clamp_max(height - 1)

    finite = torch.isfinite(M).all(dim=(1, 2)) & torch.isfinite(mu).all(dim=1)
    keep = (
        finite
        & (depths > near)
        & (depths < far)
        & (r_sq >= 0)
        & (x0 <= x1)
        & (y0 <= y1)
    )
    half = torch.maximum(torch.maximum(half_x, half_y), lowpass)
    half = torch.where(whole, torch.full_like(half, float(max(width, height))), half)
    radii = torch.where(keep, half.ceil().clamp(1, max(width, height)), torch.zeros_like(half))

    culled = torch.tensor([0, 0, -1, -1], dtype=torch.float64, device=M.device)
    rects = torch.stack([x0, y0, x1, y1], dim=-1)
    rects = torch.where(keep[:, None], rects, culled)
    # Non-finite inputs must not reach the integer cast.
    rects = torch.nan_to_num(rects, nan=-1.0)
    return rects.to(torch.int32), radii.nan_to_num(0.0).to(torch.int32)


def lowpass_inv_sq(lowpass_radius_px: float) -> float:
    """1 / sigma^2 of the low-pass filter: the factor of |d|^2 in rho_2d (2DGS: 2)."""
    return 1.0 / (lowpass_radius_px * lowpass_radius_px)


__all__ = [
    "ProjectedSurfels",
    "cutoff_radius_sq",
    "lowpass_inv_sq",
    "project_surfels",
    "quats_to_rotmats",
]
