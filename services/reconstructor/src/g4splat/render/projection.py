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
    # Batched [N, 3, 3] @ [3, 3] products fold into one matrix multiply; [3, 3] @ [N, 3, 3]
    # would not, hence the transposed (row-vector) layout here.
    centres = means @ R_cw.T + t_cw  # [N, 3]
    axes = quats_to_rotmats(quats).transpose(1, 2) @ R_cw.T  # [N, 3, 3], row k: local axis k
    depths = centres[:, 2]
    centre_column = centres @ K.T  # [N, 3] = z * (mu_x, mu_y, 1)
    means2d = centre_column[:, :2] / centre_column[:, 2:3]
    if screen_offset is not None:
        # Shifts the ray transform only, not the low-pass centre, as 2DGS and gsplat do.
        shift = torch.cat([depths[:, None] * screen_offset, torch.zeros_like(depths[:, None])], dim=-1)
        centre_column = centre_column + shift
    tangent_columns = axes[:, :2] * scales[:, :, None]  # [N, 2, 3]: s_u t_u, s_v t_v
    columns = torch.cat([tangent_columns @ K.T, centre_column[:, None, :]], dim=1)  # [N, 3, 3] = M^T
    transforms = columns.transpose(1, 2).contiguous()

    normals = axes[:, 2]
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

    # Disks that reach the camera plane do not image to an ellipse: box their clipped part.
    clipped = ~is_ellipse & (depths > near)
    if bool(clipped.any()):
        box = _clipped_disk_box(M[clipped], r_sq_safe[clipped].sqrt(), near)
        box_cx[clipped] = (box[:, 0] + box[:, 2]) / 2
        box_cy[clipped] = (box[:, 1] + box[:, 3]) / 2
        half_x[clipped] = (box[:, 2] - box[:, 0]) / 2
        half_y[clipped] = (box[:, 3] - box[:, 1]) / 2

    lowpass = r_sq_safe.sqrt() * lowpass_radius_px
    x_lo = torch.minimum(box_cx - half_x, mu[:, 0] - lowpass)
    x_hi = torch.maximum(box_cx + half_x, mu[:, 0] + lowpass)
    y_lo = torch.minimum(box_cy - half_y, mu[:, 1] - lowpass)
    y_hi = torch.maximum(box_cy + half_y, mu[:, 1] + lowpass)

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
    radii = torch.where(keep, half.ceil().clamp(1, max(width, height)), torch.zeros_like(half))

    culled = torch.tensor([0, 0, -1, -1], dtype=torch.float64, device=M.device)
    rects = torch.stack([x0, y0, x1, y1], dim=-1)
    rects = torch.where(keep[:, None], rects, culled)
    # Non-finite inputs must not reach the integer cast.
    rects = torch.nan_to_num(rects, nan=-1.0)
    return rects.to(torch.int32), radii.nan_to_num(0.0).to(torch.int32)


def _clipped_disk_box(M: Tensor, radius: Tensor, near: float, sides: int = 32) -> Tensor:
    """Pixel bounding boxes of the parts of surfel disks that lie beyond the near plane.

    For disks that reach the camera plane, whose image is not an ellipse: a polygon that
    circumscribes the disk u^2 + v^2 <= radius^2 is clipped to camera z >= near (exactly, in
    homogeneous pixel coordinates, since M is linear in (u, v, 1)) and its vertices projected.

    Args:
        M: [S, 3, 3] ray transforms (float64).
        radius: [S] disk radii in surfel units.
        near: clipping depth.
    Returns:
        [S, 4] (x_min, y_min, x_max, y_max) in pixels; +inf/-inf where nothing is beyond near.
    """
    theta = torch.arange(sides, dtype=M.dtype, device=M.device) * (2 * torch.pi / sides)
    outer = radius[:, None] / torch.cos(torch.tensor(torch.pi / sides, dtype=M.dtype))  # [S, 1]
    q = torch.stack([outer * torch.cos(theta), outer * torch.sin(theta), torch.ones_like(outer).expand(-1, sides)], -1)
    h = q @ M.transpose(1, 2)  # [S, K, 3] homogeneous pixels (x z, y z, z)
    h_next = torch.roll(h, -1, dims=1)
    z, z_next = h[..., 2], h_next[..., 2]
    inside = z >= near
    crosses = inside != (z_next >= near)
    t = ((near - z) / torch.where(crosses, z_next - z, torch.ones_like(z))).clamp(0.0, 1.0)
    crossing = h + t[..., None] * (h_next - h)
    points = torch.cat([h, crossing], dim=1)
    keep = torch.cat([inside, crosses], dim=1)
    pixels = points[..., :2] / points[..., 2:3].clamp_min(near)
    inf = torch.full_like(pixels[..., 0], float("inf"))
    lo = torch.where(keep[..., None], pixels, inf[..., None]).amin(dim=1)
    hi = torch.where(keep[..., None], pixels, -inf[..., None]).amax(dim=1)
    return torch.cat([lo, hi], dim=-1)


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
