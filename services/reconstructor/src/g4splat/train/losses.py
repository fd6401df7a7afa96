"""The training losses, each a pure function of rendered maps, supervision and surfel scales.

Conventions: images are [H, W, C] (channels last, like `RasterOutput`), depths are camera
z-depth [H, W] in scene units, normals are camera-frame [H, W, 3] facing the camera
(n . ray < 0), and `valid` masks are [H, W] bool. Supervision depth is invalid where it is
NaN, not finite or <= 0; such pixels never enter a loss. Every masked loss is a mean over its
valid pixels and is an exact zero (still connected to the graph) when there are none.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from g4splat.geometry.depth import mean_curvature, unproject_depth
from g4splat.train.config import DepthLossKind
from g4splat.train.ssim import ssim

MIN_RENDERED_NORMAL_NORM = 0.1
"""Rendered normals shorter than this (almost empty pixels) are left out of the curvature term."""


def masked_mean(values: Tensor, valid: Tensor) -> Tensor:
    """Mean of `values` [...] over `valid` [...] (bool); 0 (with gradient path) if none are valid."""
    return values.masked_fill(~valid, 0.0).sum() / valid.sum().clamp(min=1)


def rgb_loss(
    rendered: Tensor,
    target: Tensor,
    *,
    lambda_dssim: float = 0.2,
    window: int = 11,
    sigma: float = 1.5,
) -> Tensor:
    """3DGS/2DGS photometric loss: (1 - lambda_dssim) L1 + lambda_dssim (1 - SSIM).

    Args:
        rendered, target: [H, W, 3] in [0, 1].
        lambda_dssim: SSIM share (default 0.2).
        window, sigma: SSIM Gaussian window (default 11 px, sigma 1.5 px).
    Returns:
        scalar.
    """
    l1 = (rendered - target).abs().mean()
    return (1.0 - lambda_dssim) * l1 + lambda_dssim * (1.0 - ssim(rendered, target, window=window, sigma=sigma))


def depth_distortion_loss(distortion: Tensor, scale: float = 1.0) -> Tensor:
    """2DGS depth distortion: the mean of the rasterizer's per-pixel distortion map / scale^2.

    The rasterizer's map is sum_{i<j} w_i w_j (z_i - z_j)^2 on camera depth in scene units
    (render/semantics.md); 2DGS applies the same squared form to its NDC depth. Dividing by
    the squared scene extent makes the term independent of the scene's unknown scale, so the
    lambda_dist values are comparable across scenes (not numerically equal to 2DGS's).

    Args:
        distortion: [H, W, 1] per-pixel distortion.
        scale: scene extent (scene units).
    Returns:
        scalar (0 where each ray meets at most one surfel).
    """
    return distortion.mean() / (scale * scale)


def depth_normal_consistency_loss(normals_rendered: Tensor, normals_from_depth: Tensor, alpha: Tensor) -> Tensor:
    """2DGS depth-normal consistency: mean over pixels of 1 - n_render . (n_depth * alpha).

    As in the 2DGS code, the rendered normal is the alpha-weighted composite (not
    normalised), the depth normal is a unit normal scaled by the detached alpha, so a fully
    opaque pixel contributes 1 - cos(angle between the two normals).

    Args:
        normals_rendered: [H, W, 3] composited surfel normals.
        normals_from_depth: [H, W, 3] unit normals of the rendered depth (zero where
            undefined), as `RasterOutput.normals_from_depth`.
        alpha: [H, W, 1] accumulated opacity.
    Returns:
        scalar in [0, 2].
    """
    return (1.0 - (normals_rendered * normals_from_depth).sum(dim=-1) * alpha.detach()[..., 0]).mean()


def supervision_valid(depth: Tensor, mask: Tensor | None = None) -> Tensor:
    """[H, W] bool: supervision depth `depth` [H, W] is finite and > 0 (and `mask` [H, W] is set)."""
    valid = torch.isfinite(depth) & (torch.nan_to_num(depth, nan=0.0) > 0)
    if mask is not None:
        valid = valid & mask.bool()
    return valid


def depth_loss(
    depth: Tensor,
    depth_sup: Tensor,
    valid: Tensor,
    *,
    kind: DepthLossKind = DepthLossKind.LOG_L1,
    extent: float = 1.0,
) -> Tensor:
    """MAtCha structure loss, depth term.

    LOG_L1 is |log d - log d_sup|: a global scaling d = s d_sup costs |log s| everywhere.
    Pixels where the render is empty (d <= 0) carry no LOG_L1 term. LOG1P_ABS is MAtCha's
    released form log(1 + |d - d_sup| / extent) (MAtCha divides by nothing: its scenes are
    normalised, our `extent` plays that role).

    Args:
        depth: [H, W] rendered z-depth.
        depth_sup: [H, W] supervision z-depth (invalid values are ignored through `valid`).
        valid: [H, W] bool.
        kind: which form.
        extent: scene extent for LOG1P_ABS.
    Returns:
        scalar.
    """
    safe_sup = torch.where(valid, depth_sup, torch.ones_like(depth_sup))
    if kind is DepthLossKind.LOG_L1:
        rendered = depth > 0
        per_pixel = (torch.log(depth.clamp(min=1e-12)) - torch.log(safe_sup)).abs()
        return masked_mean(per_pixel, valid & rendered)
    per_pixel = torch.log1p((depth - safe_sup).abs() / extent)
    return masked_mean(per_pixel, valid)


def normal_prior_loss(normals_rendered: Tensor, normals_sup: Tensor, valid: Tensor) -> Tensor:
    """MAtCha structure loss, normal term: mean over valid pixels of 1 - n_render . n_sup.

    The rendered normal is the alpha-weighted composite (MAtCha code: `rend_normal`), so an
    opaque pixel contributes 1 - cos(theta).

    Args:
        normals_rendered: [H, W, 3].
        normals_sup: [H, W, 3] unit supervision normals (any value, NaN included, where
            not valid).
        valid: [H, W] bool.
    Returns:
        scalar.
    """
    n_sup = normals_sup.masked_fill(~valid[..., None], 0.0)
    return masked_mean(1.0 - (normals_rendered * n_sup).sum(dim=-1), valid)


@dataclass(frozen=True)
class CurvatureTarget:
    """The supervision side of the curvature term, computed once per view.

    Attributes:
        points: [H, W, 3] camera-frame points of the supervision depth.
        footprint: [H, W] pixel footprint z / f (scene units per pixel).
        curvature: [H, W] `mean_curvature` of the supervision normals.
        valid: [H, W] bool, supervision normals valid.
        curvature_valid: [H, W] bool, `curvature` defined.
    """

    points: Tensor
    footprint: Tensor
    curvature: Tensor
    valid: Tensor
    curvature_valid: Tensor


def curvature_target(normals_sup: Tensor, depth_sup: Tensor, K: Tensor, valid: Tensor) -> CurvatureTarget:
    """Prepare `curvature_loss`'s supervision: normals_sup [H, W, 3], depth_sup [H, W],
    K [3, 3], valid [H, W] bool."""
    safe_depth = torch.where(valid, depth_sup, torch.ones_like(depth_sup))
    points = unproject_depth(safe_depth, K)
    curvature, curvature_valid = mean_curvature(torch.nan_to_num(normals_sup), points, valid)
    focal = torch.sqrt(K[0, 0] * K[1, 1]).to(depth_sup)
    return CurvatureTarget(
        points=points,
        footprint=safe_depth / focal,
        curvature=curvature,
        valid=valid,
        curvature_valid=curvature_valid,
    )


def curvature_loss(normals_rendered: Tensor, target: CurvatureTarget) -> Tensor:
    """MAtCha structure loss, curvature term: |curv(n_render) - curv(n_sup)|, per pixel footprint.

    MAtCha's code compares the L1 norm of a 4-neighbour Laplacian of the two normal maps in
    pixel units (`normal2curv`, from Gaussian Surfels). We compare the curvature k1 + k2 of
    both normal fields on the supervision's surface (`mean_curvature`) times the pixel
    footprint z / f, i.e. the change of normal per pixel: dimensionless, hence independent of
    the unknown scene scale, like MAtCha's, but exact for any view direction.

    Args:
        normals_rendered: [H, W, 3] composited normals (camera frame).
        target: the supervision, from `curvature_target`.
    Returns:
        scalar.
    """
    rendered_ok = target.valid & (normals_rendered.detach().norm(dim=-1) > MIN_RENDERED_NORMAL_NORM)
    n_r = torch.where(rendered_ok[..., None], normals_rendered, torch.ones_like(normals_rendered))
    curv_r, ok_r = mean_curvature(n_r, target.points, rendered_ok)
    per_pixel = (curv_r - target.curvature).abs() * target.footprint
    return masked_mean(per_pixel, ok_r & target.curvature_valid)


def depth_order_loss(
    depth: Tensor,
    depth_sup: Tensor,
    valid: Tensor,
    *,
    extent: float,
    generator: torch.Generator | None = None,
    max_shift_ratio: float = 0.05,
    log_scale: float = 20.0,
) -> Tensor:
    """MAtCha depth-order loss on random pixel pairs: penalise pairs ordered unlike the supervision.

    Each pixel p is paired with q = p + s, s drawn uniformly in [-m, m]^2 (m = max_shift_ratio x
    max(H, W), at least 1) and clamped to the image. With dz = (d_p - d_q) / extent and
    sign = sign(d_sup_p - d_sup_q), the per-pair loss is log(1 + log_scale relu(-dz sign)):
    zero when the render orders the pair like the supervision (or the supervision is tied).
    Matches MAtCha's `compute_depth_order_loss(normalize_loss=True, log_space=True)`, plus
    a mask: pairs with an invalid supervision pixel are skipped.

    Args:
        depth: [H, W] rendered depth.
        depth_sup: [H, W] supervision depth; valid: [H, W] bool.
        extent: scene extent.
        generator: torch RNG for the pairs (seeded by the trainer).
        max_shift_ratio: pair distance bound as a fraction of the image size (0.05).
        log_scale: (20).
    Returns:
        scalar.
    """
    h, w = depth.shape
    m = max(round(max_shift_ratio * max(h, w)), 1)
    shifts = torch.randint(-m, m + 1, (h, w, 2), generator=generator, device=depth.device)
    rows = torch.arange(h, device=depth.device)[:, None].expand(h, w)
    cols = torch.arange(w, device=depth.device)[None, :].expand(h, w)
    qr = (rows + shifts[..., 0]).clamp(0, h - 1)
    qc = (cols + shifts[..., 1]).clamp(0, w - 1)
    partner = (qr * w + qc).reshape(-1)

    def at_partner(t: Tensor) -> Tensor:
        # index_select: its backward is deterministic on CPU, unlike advanced indexing's.
        return t.reshape(-1).index_select(0, partner).reshape(h, w)

    safe_sup = torch.where(valid, depth_sup, torch.zeros_like(depth_sup))
    sign = torch.sign(safe_sup - at_partner(safe_sup))
    dz = (depth - at_partner(depth)) / extent
    per_pair = torch.log1p(log_scale * torch.relu(-dz * sign))
    return masked_mean(per_pair, valid & at_partner(valid))


def anisotropy_loss(scales: Tensor, max_ratio: float = 5.0) -> Tensor:
    """Mean over surfels of max(ratio, max_ratio) - max_ratio, ratio = max scale / min scale.

    Args:
        scales: [N, 2] positive tangent scales.
        max_ratio: tolerated ratio (G4Splat code: 5).
    Returns:
        scalar, 0 when every ratio is within `max_ratio`.
    """
    ratio = scales.max(dim=-1).values / scales.min(dim=-1).values
    return (ratio.clamp(min=max_ratio) - max_ratio).mean()


def structure_factor(
    iteration: int,
    *,
    initial: float = 0.5,
    interval: int = 1000,
    base: float = 2.0,
    minimum: float = 0.015,
) -> float:
    """MAtCha's decaying structure weight: max(initial / base^(iteration // interval), minimum).

    (MAtCha `schedule_regularization_factor`, defaults 0.5, 1000, 2, 0.015.)
    """
    return max(initial / base ** (iteration // interval), minimum)


def step_schedule(iteration: int, steps: Sequence[tuple[int, float]]) -> float:
    """Piecewise-constant weight: the value of the last (after, value) with iteration > after, else 0."""
    weight = 0.0
    for after, value in steps:
        if iteration > after:
            weight = value
    return weight
