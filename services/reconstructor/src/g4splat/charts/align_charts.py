"""`align_charts`: MAtCha's chart alignment over the training views (Guédon et al., CVPR 2025).

The charts start from the aligned initial depths (holes filled by push-pull interpolation of
inverse depth), are moved to a frame where the cameras' extent is `target_scale`, and are
optimised with Adam on

    fit (confidence-weighted, to the sparse points)
    + normal_weight x normal term + curvature_weight x curvature term (structure, vs the start)
    + alignment_weight x mutual alignment of matched overlapping pixels

as MAtCha's `align_charts_in_parallel` does with its default flags.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from g4splat_shared.camera import Camera
from torch import Tensor

from g4splat.charts.config import ChartsConfig
from g4splat.charts.losses import (
    ChartPoints,
    ChartStructure,
    MatchedPairs,
    chart_structure,
    curvature_structure_loss,
    initial_matches,
    matched_alignment_loss,
    matched_pairs,
    normal_structure_loss,
    pair_projection,
    sparse_fit_loss,
)
from g4splat.charts.model import ChartDeformation
from g4splat.geometry.depth import mean_curvature, normals_from_depth, unproject_depth
from g4splat.geometry.projection import camera_tensors


@dataclass(frozen=True)
class ChartLosses:
    """Unweighted loss terms of one iteration and their weighted total."""

    iteration: int
    fit: float
    normal: float
    curvature: float
    alignment: float
    total: float


@dataclass(frozen=True)
class AlignedCharts:
    """The aligned charts, in the cameras' units.

    Attributes:
        depth: [N, H, W] float32 z-depth, finite and > 0.
        confidence: [N, H, W] float32 learnt confidence C >= 1 (1 + exp(c)).
        normals: [N, H, W, 3] float32 camera-frame unit normals facing the camera (0 on the border).
        mean_curvature: [N, H, W] float32 (k1 + k2) / 2 in 1 / scene units (0 where undefined).
        initial_depth: [N, H, W] float32 the start (holes filled).
        measured: [N, H, W] bool, False where the initial depth was a filled hole.
        scale: the factor from scene units to the optimisation frame.
        history: losses every `history_interval` iterations and at the last one.
    """

    depth: np.ndarray
    confidence: np.ndarray
    normals: np.ndarray
    mean_curvature: np.ndarray
    initial_depth: np.ndarray
    measured: np.ndarray
    scale: float
    history: tuple[ChartLosses, ...]


def fill_depth_holes(depth: np.ndarray) -> np.ndarray:
    """[H, W] depth with NaN (or <= 0) holes filled by push-pull interpolation of inverse depth.

    Each pyramid level halves the image with validity-weighted means; holes then take the
    coarser level's value, bilinearly upsampled, from the coarsest level back up.

    Raises:
        ValueError: no valid pixel at all.
    """
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        raise ValueError("cannot fill a depth map without any valid pixel")
    inverse = torch.from_numpy(np.where(valid, 1.0 / np.where(valid, depth, 1.0), 0.0)).double()[None, None]
    weight = torch.from_numpy(valid.astype(np.float64))[None, None]
    levels = [(inverse, weight)]
    while min(levels[-1][0].shape[-2:]) > 1 and levels[-1][1].min() == 0:
        value, w = levels[-1]
        summed = F.avg_pool2d(value * w, 2, ceil_mode=True)
        count = F.avg_pool2d(w, 2, ceil_mode=True)
        mean = torch.where(count > 0, summed / count.clamp(min=1e-12), torch.zeros_like(summed))
        levels.append((mean, (count > 0).double()))
    filled = levels[-1][0]
    if levels[-1][1].min() == 0:
        filled = torch.full_like(filled, float((levels[-1][0] * levels[-1][1]).sum() / levels[-1][1].sum()))
    for value, w in reversed(levels[:-1]):
        up = F.interpolate(filled, size=value.shape[-2:], mode="bilinear", align_corners=False)
        filled = torch.where(w > 0, value, up)
    return (1.0 / filled[0, 0]).numpy().astype(np.float32)


def camera_extent(cameras: Sequence[Camera], margin: float) -> float:
    """`margin` x the largest distance of a camera centre from their mean (3DGS getNerfppNorm)."""
    centers = np.stack([c.center for c in cameras])
    return float(margin * np.linalg.norm(centers - centers.mean(axis=0), axis=1).max())


CHART_PARTS = ("model", "fit", "structure", "structure_losses", "alignment", "backward", "optimizer")
"""The parts of one `chart_step`, in order; `chart_step` marks the end of each."""


@dataclass
class ChartProblem:
    """One alignment, set up by `prepare_charts`: charts in the frame where the cameras' extent
    is `target_scale`, the model and its optimiser, and what every iteration compares against.

    Attributes:
        start: [N, H, W] initial depths with holes filled (camera units).
        measured: [N, H, W] bool, where the input depth was known.
        scale: scene units -> alignment frame.
        K: [N, 3, 3]; w2c: [N, 4, 4] with translations scaled.
        matches: [N, N, H, W] bool, the pairs' matched pixels on the initial charts (fixed);
            pairs: their entries as the alignment term evaluates them (`matched_pairs`).
    """

    config: ChartsConfig
    start: np.ndarray
    measured: np.ndarray
    scale: float
    K: Tensor
    w2c: Tensor
    chart_points: list[ChartPoints]
    model: ChartDeformation
    optimizer: torch.optim.Optimizer
    initial_structure: ChartStructure
    matches: Tensor
    pairs: MatchedPairs


@dataclass(frozen=True)
class StepTerms:
    """The loss terms of one `chart_step` (tensors of the graph it just stepped)."""

    fit: Tensor
    normal: Tensor
    curvature: Tensor
    alignment: Tensor
    total: Tensor


def prepare_charts(
    depth: np.ndarray,
    cameras: Sequence[Camera],
    points: Sequence[tuple[np.ndarray, np.ndarray]],
    config: ChartsConfig,
    *,
    seed: int = 0,
    device: str = "cpu",
) -> ChartProblem:
    """The set-up of `align_charts` (same arguments), before its first iteration."""
    n, h, w = depth.shape
    if len(cameras) != n or len(points) != n:
        raise ValueError(f"{n} depth maps need {n} cameras and point sets, got {len(cameras)} and {len(points)}")
    if any((c.height, c.width) != (h, w) for c in cameras):
        raise ValueError(f"cameras must all be {w}x{h}")
    measured = np.isfinite(depth) & (depth > 0)
    start = np.stack([fill_depth_holes(d) for d in depth])
    extent = max(camera_extent(cameras, config.extent_margin), config.min_extent_depth_ratio * float(np.median(start)))
    scale = config.target_scale / extent

    K, w2c = camera_tensors(cameras)
    K, w2c = K.to(device), w2c.to(device)
    w2c[:, :3, 3] *= scale
    initial = torch.from_numpy(start * scale).float().to(device)
    chart_points = [
        ChartPoints(
            uv=torch.from_numpy(np.asarray(uv, np.float32)).to(device),
            depth=torch.from_numpy(np.asarray(z, np.float32) * scale).to(device),
        )
        for uv, z in points
    ]
    generator = torch.Generator().manual_seed(seed)
    model = ChartDeformation(
        initial,
        K,
        grid_resolutions=config.grid_resolutions,
        features_per_grid=config.features_per_grid,
        depth_bins=config.depth_bins,
        mlp_layers=config.mlp_layers,
        mlp_width=config.mlp_width,
        init_range=config.init_range,
        deformation_radius=config.deformation_radius_factor * config.target_scale,
        generator=generator,
    ).to(device)
    matches = initial_matches(initial, K, w2c, config.attraction_threshold * config.target_scale)
    groups = model.parameter_groups()
    optimizer = torch.optim.Adam(
        [
            {"params": groups["encodings"], "lr": config.encodings_lr},
            {"params": groups["mlp"], "lr": config.mlp_lr},
            {"params": groups["confidence"], "lr": config.confidence_lr},
        ],
        eps=1e-15,
    )
    return ChartProblem(
        config=config,
        start=start,
        measured=measured,
        scale=scale,
        K=K,
        w2c=w2c,
        chart_points=chart_points,
        model=model,
        optimizer=optimizer,
        initial_structure=chart_structure(initial, K),
        matches=matches,
        pairs=matched_pairs(matches, pair_projection(K, w2c, h, w, initial.dtype)),
    )


def chart_step(problem: ChartProblem, mark: Callable[[str], None] | None = None) -> StepTerms:
    """One Adam iteration of the alignment; `mark(part)` after each of `CHART_PARTS` (the
    benchmark times them)."""
    p, config = problem, problem.config
    done = mark or (lambda part: None)
    state = p.model()
    done("model")
    fit = sparse_fit_loss(state.depth, state.confidence, p.chart_points, config.confidence_weighting)
    done("fit")
    structure = chart_structure(state.depth, p.K)
    done("structure")
    normal = normal_structure_loss(structure, p.initial_structure)
    curvature = curvature_structure_loss(structure, p.initial_structure)
    done("structure_losses")
    if len(p.chart_points) > 1:
        alignment = matched_alignment_loss(state.depth, p.pairs)
    else:
        alignment = state.depth.sum() * 0.0
    total = (
        fit
        + config.normal_weight * normal
        + config.curvature_weight * curvature
        + config.alignment_weight * alignment
    )
    done("alignment")
    p.optimizer.zero_grad(set_to_none=True)
    total.backward()
    done("backward")
    p.optimizer.step()
    done("optimizer")
    return StepTerms(fit=fit, normal=normal, curvature=curvature, alignment=alignment, total=total)


def align_charts(
    depth: np.ndarray,
    cameras: Sequence[Camera],
    points: Sequence[tuple[np.ndarray, np.ndarray]],
    config: ChartsConfig,
    *,
    seed: int = 0,
    device: str = "cpu",
    progress: Callable[[float, str], None] | None = None,
) -> AlignedCharts:
    """Align the charts of N views.

    Args:
        depth: [N, H, W] initial z-depths in scene units, NaN where unknown (each view needs
            at least one valid pixel).
        cameras: N pinhole cameras at [H, W].
        points: per view (uv [M, 2], depth [M]) of the sparse points it sees (M may be 0).
        config: the charts section.
        seed: seeds the initial features and MLP weights.
        device: torch device.
        progress: called with (fraction, message); may raise to stop.
    Returns:
        `AlignedCharts`.
    """
    problem = prepare_charts(depth, cameras, points, config, seed=seed, device=device)
    model, K, scale, n = problem.model, problem.K, problem.scale, depth.shape[0]
    history = []
    for iteration in range(1, config.iterations + 1):
        terms = chart_step(problem)
        if iteration % config.history_interval == 0 or iteration == config.iterations:
            history.append(
                ChartLosses(
                    iteration=iteration,
                    fit=float(terms.fit.detach()),
                    normal=float(terms.normal.detach()),
                    curvature=float(terms.curvature.detach()),
                    alignment=float(terms.alignment.detach()),
                    total=float(terms.total.detach()),
                )
            )
            if progress is not None:
                progress(iteration / config.iterations, f"chart alignment {iteration}/{config.iterations}")

    with torch.no_grad():
        final = model()
        final_depth = (final.depth / scale).double()
        K64 = K.double()
        normals, curvatures = [], []
        for i in range(n):
            valid = torch.isfinite(final_depth[i]) & (final_depth[i] > 0)
            normal_map, normal_ok = normals_from_depth(final_depth[i], K64[i], valid)
            k, _ = mean_curvature(normal_map, unproject_depth(final_depth[i], K64[i]), normal_ok)
            normals.append(normal_map)
            curvatures.append(k / 2.0)
    return AlignedCharts(
        depth=final_depth.float().cpu().numpy(),
        confidence=final.confidence.float().cpu().numpy(),
        normals=torch.stack(normals).float().cpu().numpy(),
        mean_curvature=torch.stack(curvatures).float().cpu().numpy(),
        initial_depth=problem.start,
        measured=problem.measured,
        scale=scale,
        history=tuple(history),
    )
