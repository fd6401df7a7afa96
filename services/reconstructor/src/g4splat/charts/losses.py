"""The chart alignment losses of MAtCha (Guédon et al., CVPR 2025, Sec. 3.2 and its code).

All charts share one image size: depths are [N, H, W], cameras K [N, 3, 3] and world-to-camera
[N, 4, 4] in the optimisation frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from g4splat.geometry.depth import mean_curvature, normals_from_depth, unproject_depth
from g4splat.geometry.projection import inside_image, pixel_grid, sample_map, to_grid


@dataclass(frozen=True)
class ChartPoints:
    """The sparse points one chart sees: uv [M, 2] pixels and depth [M] z-depth (M may be 0)."""

    uv: Tensor
    depth: Tensor


@dataclass(frozen=True)
class ChartStructure:
    """Normals [N, H, W, 3] (camera frame, facing the camera), their validity [N, H, W], and the
    curvature k1 + k2 times the pixel footprint z / f [N, H, W] (dimensionless) with its validity."""

    normals: Tensor
    normals_valid: Tensor
    curvature: Tensor
    curvature_valid: Tensor


def sparse_fit_loss(
    depth: Tensor,
    confidence: Tensor,
    points: Sequence[ChartPoints],
    confidence_weighting: float,
) -> Tensor:
    """Fit of the charts to the sparse points, weighted by the learnable confidence.

    Per point, with d and C the chart's depth and confidence sampled (bilinearly) where the point
    projects and z its depth: C |d - z| - confidence_weighting x log C, averaged over all points
    of all charts. Minimising over C alone gives C = confidence_weighting / |d - z| (clamped at
    C >= 1): points a chart cannot reach without breaking its shape get a low weight.

    Args:
        depth: [N, H, W]; confidence: [N, H, W] >= 1.
        points: per chart its points.
        confidence_weighting: the -log C weight (MAtCha: 0.2).
    Returns:
        scalar; 0 (with a graph) when no chart sees a point.
    """
    terms = []
    for i, pts in enumerate(points):
        if len(pts.depth) == 0:
            continue
        d = sample_map(depth[i], pts.uv)
        c = sample_map(confidence[i], pts.uv)
        terms.append(c * (d - pts.depth).abs() - confidence_weighting * torch.log(c))
    if not terms:
        return depth.sum() * 0.0
    return torch.cat(terms).mean()


def chart_structure(depth: Tensor, K: Tensor) -> ChartStructure:
    """Normals and footprint-scaled curvature of each chart (see `ChartStructure`).

    Args:
        depth: [N, H, W] > 0; K: [N, 3, 3].
    """
    valid = torch.isfinite(depth) & (depth > 0)
    points = unproject_depth(torch.where(valid, depth, torch.ones_like(depth)), K)
    normals, normals_ok = normals_from_depth(depth, K, valid)
    curvature, curvature_ok = mean_curvature(normals, points, normals_ok)
    focal = torch.sqrt(K[:, 0, 0] * K[:, 1, 1]).to(depth)[:, None, None]
    return ChartStructure(normals, normals_ok, curvature * depth / focal, curvature_ok)


def normal_structure_loss(current: ChartStructure, initial: ChartStructure) -> Tensor:
    """Mean of 1 - n . n0 over pixels where both normals are defined (MAtCha's normal term)."""
    ok = current.normals_valid & initial.normals_valid
    cosine = (current.normals * initial.normals).sum(dim=-1)
    return torch.where(ok, 1.0 - cosine, torch.zeros_like(cosine)).sum() / ok.sum().clamp(min=1)


def curvature_structure_loss(current: ChartStructure, initial: ChartStructure) -> Tensor:
    """Mean of |k - k0| over pixels where both are defined (MAtCha's curvature term).

    Both curvatures are footprint-scaled (change of normal per pixel), as MAtCha's pixel-space
    normal Laplacian is, so the term does not depend on the scene's scale.
    """
    ok = current.curvature_valid & initial.curvature_valid
    diff = (current.curvature - initial.curvature).abs()
    return torch.where(ok, diff, torch.zeros_like(diff)).sum() / ok.sum().clamp(min=1)


@dataclass(frozen=True)
class PairProjection:
    """Where chart i's pixels land in camera j, as a function of their depth d: the point is
    d A[j, i, p] + c[j, i] with rows K_j's first two rows times the camera point, then its z.

    A and c do not depend on the depths: an alignment computes them once (`pair_projection`),
    and each iteration's projection of all pairs is then one multiply-add.
    """

    A: Tensor  # [N (target), N (source), H, W, 3]
    c: Tensor  # [N (target), N (source), 1, 1, 3]


def pair_projection(K: Tensor, world_to_camera: Tensor, height: int, width: int, dtype: torch.dtype) -> PairProjection:
    """`PairProjection` of charts [height, width] with K [N, 3, 3] and world_to_camera [N, 4, 4],
    composed in float64 and stored in `dtype`."""
    K64, w2c = K.double(), world_to_camera.double()
    R, t = w2c[:, :3, :3], w2c[:, :3, 3]
    relative = R[:, None] @ R.transpose(-1, -2)[None]  # [j, i, 3, 3]: camera i to camera j
    rows = K64.clone()
    rows[:, 2] = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64, device=K.device)
    M = rows[:, None] @ relative
    c = (rows[:, None] @ (t[:, None, :, None] - relative @ t[None, :, :, None]))[..., 0]  # [j, i, 3]
    grid = pixel_grid(height, width, torch.float64, K.device)
    uv1 = torch.cat([grid, torch.ones_like(grid[..., :1])], dim=-1)
    rays = torch.einsum("iab,hwb->ihwa", torch.linalg.inv(K64), uv1)
    A = torch.einsum("jiab,ihwb->jihwa", M, rays)
    return PairProjection(A=A.to(dtype), c=c[:, :, None, None, :].to(dtype))


def cross_chart_depth_errors(
    depth: Tensor, K: Tensor, world_to_camera: Tensor, projection: PairProjection | None = None
) -> tuple[Tensor, Tensor]:
    """Disagreement between every pair of charts.

    For chart i's pixel p lifted to X_ip and every chart j: e[j, i, p] = |z_j(X_ip) - D_j(pi_j(X_ip))|,
    the gap along j's ray between the point and chart j's surface there (bilinear sample).

    Args:
        depth: [N, H, W]; K: [N, 3, 3]; world_to_camera: [N, 4, 4].
        projection: `pair_projection` of these cameras, computed here when None.
    Returns:
        errors [N (target j), N (source i), H, W] (0 where not seen) and seen [N, N, H, W] bool:
        X_ip in front of j and inside its image.
    """
    n, h, w = depth.shape
    if projection is None:
        projection = pair_projection(K, world_to_camera, h, w, depth.dtype)
    p = depth[None, ..., None] * projection.A + projection.c  # [N (target), N (source), H, W, 3]
    z = p[..., 2]
    safe_z = torch.where(z.abs() > 1e-12, z, torch.full_like(z, 1e-12))
    uv = p[..., :2] / safe_z[..., None]
    inside = (z > 1e-6) & inside_image(uv, h, w)
    grid = to_grid(uv.reshape(n, n * h, w, 2), h, w)
    sampled = F.grid_sample(depth[:, None], grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    error = (z - sampled.reshape(n, n, h, w)).abs()
    return torch.where(inside, error, torch.zeros_like(error)), inside


def initial_matches(depth: Tensor, K: Tensor, world_to_camera: Tensor, threshold: float) -> Tensor:
    """[N, N, H, W] bool: pixels of chart i that chart j sees within `threshold` of its surface.

    MAtCha's `Matcher3D.match` on the initial charts; the pairs stay fixed during the alignment.
    The diagonal (a chart with itself) is all True and contributes nothing.
    """
    with torch.no_grad():
        errors, seen = cross_chart_depth_errors(depth, K, world_to_camera)
        return seen & (errors < threshold)


def alignment_loss(
    depth: Tensor, K: Tensor, world_to_camera: Tensor, matches: Tensor, projection: PairProjection | None = None
) -> Tensor:
    """Mutual alignment of overlapping charts: the depth gaps of the matched pixels.

    As in MAtCha's code the mean runs over all N x N x H x W entries (unmatched ones count as
    0), so the weight of the term is the paper's whatever the overlap.

    Args:
        depth: [N, H, W]; K: [N, 3, 3]; world_to_camera: [N, 4, 4].
        matches: [N, N, H, W] bool from `initial_matches`.
        projection: `pair_projection` of these cameras (constant over an alignment), or None.
    Returns:
        scalar.
    """
    errors, seen = cross_chart_depth_errors(depth, K, world_to_camera, projection)
    keep = matches & seen
    return torch.where(keep, errors, torch.zeros_like(errors)).mean()


@dataclass(frozen=True)
class MatchedPairs:
    """The entries of `initial_matches` that can disagree, set up once per alignment: off the
    diagonal (a chart seen from its own camera lands on its own pixel, error 0), grouped by
    target chart j into rows padded to the longest.

    `alignment_loss` projects every pixel of every chart into every camera each iteration,
    though the matches never change and about half the entries are unmatched; this keeps,
    per matched entry, only its source pixel and its `PairProjection` coefficients.
    """

    source: Tensor  # [N (target), M] long: flat index i * H * W + p of the source pixel (0 in padding)
    A: Tensor  # [3, N, M]: A[j, i, p] by component (0 in padding)
    c: Tensor  # [3, N, M]: c[j, i] by component (0 in padding)
    valid: Tensor  # [N, M] bool: False in padding
    entries: int  # N x N x H x W, the mean's denominator (as in `alignment_loss`)


def matched_pairs(matches: Tensor, projection: PairProjection) -> MatchedPairs:
    """`MatchedPairs` of matches [N, N, H, W] bool (`initial_matches`) and the cameras' `projection`."""
    n = matches.shape[0]
    off_diagonal = matches & ~torch.eye(n, dtype=torch.bool, device=matches.device)[:, :, None, None]
    per_target = [torch.nonzero(off_diagonal[j].reshape(-1))[:, 0] for j in range(n)]
    longest = max(1, max(len(s) for s in per_target))
    source = torch.zeros(n, longest, dtype=torch.long, device=matches.device)
    valid = torch.zeros(n, longest, dtype=torch.bool, device=matches.device)
    A = projection.A.new_zeros(3, n, longest)
    c = projection.c.new_zeros(3, n, longest)
    pixels = matches[0, 0].numel()
    for j, flat in enumerate(per_target):
        count = len(flat)
        source[j, :count], valid[j, :count] = flat, True
        A[:, j, :count] = projection.A[j].reshape(-1, 3)[flat].T
        c[:, j, :count] = projection.c[j, flat // pixels, 0, 0].T
    return MatchedPairs(source=source, A=A, c=c, valid=valid, entries=matches.numel())


def matched_alignment_loss(depth: Tensor, pairs: MatchedPairs) -> Tensor:
    """`alignment_loss` of the matches `pairs` holds, on their entries only.

    Each entry's gap is computed with the same operations as in `cross_chart_depth_errors`;
    only the order of the final sum differs.

    Args:
        depth: [N, H, W].
        pairs: `matched_pairs` of the alignment's matches and cameras.
    Returns:
        scalar.
    """
    n, h, w = depth.shape
    d = depth.reshape(-1).index_select(0, pairs.source.reshape(-1)).reshape(pairs.source.shape)  # [N, M]
    x, y, z = (d * pairs.A[k] + pairs.c[k] for k in range(3))
    safe_z = torch.where(z.abs() > 1e-12, z, torch.full_like(z, 1e-12))
    u, v = x / safe_z, y / safe_z
    inside = pairs.valid & (z > 1e-6) & (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
    grid = torch.stack([(u + 0.5) / w * 2.0 - 1.0, (v + 0.5) / h * 2.0 - 1.0], dim=-1)[:, None]  # [N, 1, M, 2]
    sampled = F.grid_sample(depth[:, None], grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    error = (z - sampled[:, 0, 0]).abs()
    return torch.where(inside, error, torch.zeros_like(error)).sum() / pairs.entries
