"""All-pairs chart disagreement in one batch against the loop over target charts it replaced."""

from __future__ import annotations

import numpy as np
import torch
from charts_analytic import wall_camera, wall_depth

from g4splat.charts.losses import (
    alignment_loss,
    cross_chart_depth_errors,
    matched_alignment_loss,
    matched_pairs,
    pair_projection,
)
from g4splat.geometry.projection import backproject, camera_tensors, inside_image, project, sample_map


def _reference(depth: torch.Tensor, K: torch.Tensor, w2c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    n, h, w = depth.shape
    points = backproject(depth, K, w2c)
    errors, seen = [], []
    for j in range(n):
        uv, z = project(points, K[j], w2c[j])
        inside = (z > 1e-6) & inside_image(uv, h, w)
        error = (z - sample_map(depth[j], uv)).abs()
        errors.append(torch.where(inside, error, torch.zeros_like(error)))
        seen.append(inside)
    return torch.stack(errors), torch.stack(seen)


def _inputs() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    cams = [wall_camera(x, yaw_degrees=yaw) for x, yaw in ((0.0, 0.0), (0.4, 12.0), (-0.7, -20.0))]
    K, w2c = camera_tensors(cams)
    bumps = 0.05 * torch.rand(3, cams[0].height, cams[0].width, generator=torch.Generator().manual_seed(0))
    depth = torch.from_numpy(np.stack([wall_depth(c) for c in cams])).float() + bumps
    return depth, K, w2c


def test_batched_errors_match_the_loop_over_targets():
    depth, K, w2c = _inputs()
    errors, seen = cross_chart_depth_errors(depth, K, w2c)
    ref_errors, ref_seen = _reference(depth, K, w2c)
    assert torch.equal(seen, ref_seen)
    assert 0.1 < float(seen.float().mean()) < 1.0, "some pixels project outside the other charts"
    # float32 round-off of the projected pixel times the bumpy depth's slope (errors up to ~2).
    assert torch.allclose(errors, ref_errors, atol=5e-5)
    # The composed projection is the same map: in float64 the two agree to round-off.
    errors64, seen64 = cross_chart_depth_errors(depth.double(), K.double(), w2c.double())
    ref_errors64, ref_seen64 = _reference(depth.double(), K.double(), w2c.double())
    assert torch.equal(seen64, ref_seen64)
    assert torch.allclose(errors64, ref_errors64, atol=1e-10)


def test_alignment_gradient_matches_the_loop_over_targets():
    depth, K, w2c = _inputs()
    depth.requires_grad_()
    matches = torch.rand(3, 3, *depth.shape[1:], generator=torch.Generator().manual_seed(1)) > 0.3
    (fast,) = torch.autograd.grad(alignment_loss(depth, K, w2c, matches), depth)
    errors, seen = _reference(depth, K, w2c)
    reference = torch.where(matches & seen, errors, torch.zeros_like(errors)).mean()
    (slow,) = torch.autograd.grad(reference, depth)
    assert float(slow.abs().max()) > 0
    assert torch.allclose(fast, slow, rtol=1e-4, atol=1e-6 * float(slow.abs().max()))


def test_a_precomputed_projection_gives_the_same_errors():
    depth, K, w2c = _inputs()
    projection = pair_projection(K, w2c, depth.shape[1], depth.shape[2], depth.dtype)
    for given, computed in zip(cross_chart_depth_errors(depth, K, w2c, projection), cross_chart_depth_errors(depth, K, w2c), strict=True):
        assert torch.equal(given, computed)


def test_matched_alignment_loss_matches_the_all_pairs_one():
    depth, K, w2c = _inputs()
    matches = torch.rand(3, 3, *depth.shape[1:], generator=torch.Generator().manual_seed(1)) > 0.3
    matches[0, 2] = False  # a pair without any match
    projection = pair_projection(K, w2c, depth.shape[1], depth.shape[2], depth.dtype)
    pairs = matched_pairs(matches, projection)
    assert pairs.valid.sum() == (matches & ~torch.eye(3, dtype=torch.bool)[:, :, None, None]).sum()
    moved = (depth + 0.02 * torch.randn(depth.shape, generator=torch.Generator().manual_seed(2))).requires_grad_()
    fast = matched_alignment_loss(moved, pairs)
    slow = alignment_loss(moved, K, w2c, matches, projection)
    assert float(slow.detach()) > 0
    assert torch.allclose(fast, slow, rtol=1e-5)
    (fast_grad,) = torch.autograd.grad(fast, moved)
    (slow_grad,) = torch.autograd.grad(slow, moved)
    assert float(slow_grad.abs().max()) > 0
    assert torch.allclose(fast_grad, slow_grad, rtol=1e-5, atol=1e-6 * float(slow_grad.abs().max()))
