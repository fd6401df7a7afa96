"""Cross-view visibility counts: how many other views see each pixel's surface point.

A pixel p of view i, lifted with i's depth to X, is seen by view j when X projects inside j's
image, in front of j, and j's depth at that pixel (nearest) agrees with X's depth in j within a
relative tolerance (G4Splat: 10%): X is then neither hidden behind j's surface nor floating in
front of it.
"""

from __future__ import annotations

import torch
from torch import Tensor

from g4splat.geometry.projection import backproject, inside_image, project, sample_map


def visibility_counts(
    depth: Tensor,
    K: Tensor,
    world_to_camera: Tensor,
    relative_tolerance: float = 0.1,
) -> Tensor:
    """For each pixel of each view, the number of other views that see its point.

    Args:
        depth: [N, H, W] z-depth maps, NaN or <= 0 where unknown.
        K: [N, 3, 3] intrinsics at [H, W]; world_to_camera: [N, 4, 4].
        relative_tolerance: |z_j(X) - D_j| <= this x D_j counts as seen (0.1 = 10%).
    Returns:
        [N, H, W] int64 counts in [0, N - 1]; 0 where the view's own depth is unknown.
    """
    if depth.dim() != 3:
        raise ValueError(f"depth must be [N, H, W], got {list(depth.shape)}")
    n, h, w = depth.shape
    if K.shape != (n, 3, 3) or world_to_camera.shape != (n, 4, 4):
        raise ValueError(f"K must be [{n}, 3, 3] and world_to_camera [{n}, 4, 4]")
    depth = depth.detach().double()
    known = torch.isfinite(depth) & (depth > 0)
    safe = torch.where(known, depth, torch.ones_like(depth))
    points = backproject(safe, K.double(), world_to_camera.double())
    counts = torch.zeros((n, h, w), dtype=torch.int64)
    for j in range(n):
        others = [i for i in range(n) if i != j]
        if not others:
            continue
        uv, z = project(points[others], K[j].double(), world_to_camera[j].double())
        target = sample_map(torch.where(known[j], depth[j], torch.zeros_like(depth[j])), uv, mode="nearest")
        seen = (
            known[others]
            & (z > 0)
            & inside_image(uv, h, w)
            & (target > 0)
            & ((z - target).abs() <= relative_tolerance * target)
        )
        counts[others] += seen.long()
    return counts
