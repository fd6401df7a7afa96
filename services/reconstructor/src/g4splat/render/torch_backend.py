"""Pure-PyTorch compositor: the readable reference and oracle for the native backends.

It evaluates every (surfel, pixel) pair inside the surfels' coverage boxes at once and lets
autograd differentiate it; the maths is that of `semantics.md`, line by line.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from g4splat.render.compositing import Composited
from g4splat.render.projection import lowpass_inv_sq
from g4splat.render.raster_config import RasterConfig


@dataclass(frozen=True)
class Pairs:
    """Every (surfel, pixel) pair the compositor evaluates, grouped by pixel, front to back.

    Attributes:
        surfel: [P] int64 surfel index.
        pixel: [P] int64 row-major pixel index y * W + x (non-decreasing).
        x, y: [P] pixel coordinates, in the dtype of the surfels.
        segment_start: [P] int64 position of the first pair of the same pixel.
    """

    surfel: Tensor
    pixel: Tensor
    x: Tensor
    y: Tensor
    segment_start: Tensor


@dataclass(frozen=True)
class PairTerms:
    """Per-pair quantities of `semantics.md` (all [P]); differentiable where they are floats.

    Attributes:
        rho_3d, rho_2d: squared distances of the surfel and the low-pass Gaussian.
        raw_alpha: opacity * G before the clamp.
        alpha: the clamped alpha, 0 where the pair is skipped.
        hit: bool, the pair counts (c_3 != 0, alpha >= alpha_min, not nearer than `near`).
        depth: pair depth z.
        transmittance: T before the pair; after: T (1 - alpha).
        alive: bool, the pixel has not stopped before or at this pair.
        weight: w = alpha T where hit and alive, else 0.
    """

    rho_3d: Tensor
    rho_2d: Tensor
    raw_alpha: Tensor
    alpha: Tensor
    hit: Tensor
    depth: Tensor
    transmittance: Tensor
    transmittance_after: Tensor
    alive: Tensor
    weight: Tensor


def enumerate_pairs(rects: Tensor, depths: Tensor, width: int, height: int, dtype: torch.dtype) -> Pairs:
    """All pixels of every visible surfel's box, ordered by pixel then by centre depth.

    Args:
        rects: [N, 4] int32 inclusive boxes (x0, y0, x1, y1); empty where x0 > x1.
        depths: [N] centre depths: the compositing order (ties: lower index first).
    """
    device = rects.device
    rects = rects.long()
    visible = torch.nonzero((rects[:, 0] <= rects[:, 2]) & (rects[:, 1] <= rects[:, 3])).squeeze(1)
    order = visible[torch.sort(depths.detach()[visible], stable=True).indices]
    box = rects[order]
    box_w = box[:, 2] - box[:, 0] + 1
    counts = box_w * (box[:, 3] - box[:, 1] + 1)
    surfel = torch.repeat_interleave(order, counts)
    first = torch.cumsum(counts, 0) - counts
    local = torch.arange(int(counts.sum()), device=device) - torch.repeat_interleave(first, counts)
    w_rep = torch.repeat_interleave(box_w, counts)
    x = torch.repeat_interleave(box[:, 0], counts) + local % w_rep
    y = torch.repeat_interleave(box[:, 1], counts) + local // w_rep
    pixel = y * width + x
    # A stable sort by pixel keeps the depth order inside each pixel.
    by_pixel = torch.sort(pixel, stable=True).indices
    surfel, pixel, x, y = surfel[by_pixel], pixel[by_pixel], x[by_pixel], y[by_pixel]
    _, run = torch.unique_consecutive(pixel, return_counts=True)
    segment_start = torch.repeat_interleave(torch.cumsum(run, 0) - run, run)
    return Pairs(surfel, pixel, x.to(dtype), y.to(dtype), segment_start)


def evaluate_pairs(
    pairs: Pairs, means2d: Tensor, transforms: Tensor, opacities: Tensor, config: RasterConfig, near: float
) -> PairTerms:
    """The per-pair and per-pixel maths of `semantics.md` for every pair."""
    M = transforms[pairs.surfel]  # [P, 3, 3]
    m_u, m_v, m_w = M[:, 0], M[:, 1], M[:, 2]
    h_u = pairs.x[:, None] * m_w - m_u
    h_v = pairs.y[:, None] * m_w - m_v
    c = torch.linalg.cross(h_u, h_v, dim=-1)
    valid = c[:, 2] != 0
    c2 = torch.where(valid, c[:, 2], torch.ones_like(c[:, 2]))
    u = c[:, 0] / c2
    v = c[:, 1] / c2
    rho_3d = u * u + v * v
    d = torch.stack([pairs.x, pairs.y], dim=-1) - means2d[pairs.surfel]
    rho_2d = lowpass_inv_sq(config.lowpass_radius_px) * (d * d).sum(-1)
    use_3d = rho_3d <= rho_2d
    rho = torch.where(use_3d, rho_3d, rho_2d)
    raw_alpha = opacities[pairs.surfel] * torch.exp(-0.5 * rho)
    clamped = raw_alpha.clamp_max(config.alpha_max)
    depth = torch.where(use_3d, m_w[:, 0] * u + m_w[:, 1] * v + m_w[:, 2], m_w[:, 2])
    hit = valid & (clamped >= config.alpha_min) & ~(use_3d & (depth < near))
    alpha = torch.where(hit, clamped, torch.zeros_like(clamped))

    # Exclusive products of (1 - alpha) per pixel as sums of logs; float64 because the running
    # sum spans all pairs of the image before the per-pixel start is subtracted.
    log_keep = torch.log1p(-alpha).double()
    inclusive = torch.cumsum(log_keep, 0)
    before_segment = inclusive[pairs.segment_start] - log_keep[pairs.segment_start]
    log_t = inclusive - log_keep - before_segment
    transmittance = torch.exp(log_t).to(alpha.dtype)
    transmittance_after = torch.exp(log_t + log_keep).to(alpha.dtype)
    alive = (transmittance_after >= config.transmittance_min).detach()
    weight = torch.where(hit & alive, alpha * transmittance, torch.zeros_like(alpha))
    return PairTerms(
        rho_3d, rho_2d, raw_alpha, alpha, hit, depth, transmittance, transmittance_after, alive, weight
    )


def composite_torch(
    means2d: Tensor,
    transforms: Tensor,
    opacities: Tensor,
    channels: Tensor,
    rects: Tensor,
    depths: Tensor,
    width: int,
    height: int,
    config: RasterConfig,
    near: float,
) -> Composited:
    """Composite projected surfels into one image (reference implementation).

    Args:
        means2d: [N, 2] low-pass centres, pixels.
        transforms: [N, 3, 3] ray transforms (rows m_u, m_v, m_w).
        opacities: [N] in (0, 1).
        channels: [N, C] values composited with the weights (colour, normals, features).
        rects: [N, 4] int32 coverage boxes from `project_surfels`.
        depths: [N] centre depths, the compositing order (no gradient).
        width, height: image size.
        config: thresholds (`RasterConfig`).
        near: pairs whose ray meets the surfel plane nearer than this are skipped.
    Returns:
        Composited, every field differentiable w.r.t. the four float inputs.
    """
    n_pix = width * height
    pairs = enumerate_pairs(rects, depths, width, height, transforms.dtype)
    terms = evaluate_pairs(pairs, means2d, transforms, opacities, config, near)
    w = terms.weight
    z = terms.depth
    zeros = w.new_zeros(n_pix)

    image = w.new_zeros(n_pix, channels.shape[1]).index_add(0, pairs.pixel, w[:, None] * channels[pairs.surfel])
    weight_sum = zeros.index_add(0, pairs.pixel, w)
    depth_sum = zeros.index_add(0, pairs.pixel, w * z)
    depth_sq_sum = zeros.index_add(0, pairs.pixel, w * z * z)
    level = config.median_transmittance
    is_median = (
        terms.hit & terms.alive & (terms.transmittance > level) & (terms.transmittance_after <= level)
    )
    median = zeros.index_add(0, pairs.pixel[is_median], z[is_median])
    distortion = weight_sum * depth_sq_sum - depth_sum * depth_sum

    def image_of(values: Tensor) -> Tensor:
        return values.reshape(height, width, -1)

    return Composited(
        channels=image_of(image),
        alpha=image_of(weight_sum),
        depth_sum=image_of(depth_sum),
        depth_median=image_of(median),
        distortion=image_of(distortion),
    )
