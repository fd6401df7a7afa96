"""Timing of one chart-alignment iteration, part by part and as `align_charts` runs it.

The parts repeat `charts.align_charts.align_charts`'s set-up and loop body with the same
functions in the same order: the deformation model's forward, the sparse fit, the charts'
structure (normals and curvature from depth) and its two losses, the mutual alignment, the
backward and the Adam step. The whole iteration is the real function: with
`history_interval` 1 its `progress` is called at the end of every iteration, so two
consecutive calls bracket one iteration.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from g4splat_shared.camera import Camera

from g4splat.bench._train_timing import median_ms
from g4splat.charts.align_charts import align_charts, camera_extent, fill_depth_holes
from g4splat.charts.config import ChartsConfig
from g4splat.charts.losses import (
    ChartPoints,
    alignment_loss,
    chart_structure,
    curvature_structure_loss,
    initial_matches,
    normal_structure_loss,
    pair_projection,
    sparse_fit_loss,
)
from g4splat.charts.model import ChartDeformation
from g4splat.geometry.projection import camera_tensors

CHART_PARTS = ("model", "fit", "structure", "structure_losses", "alignment", "backward", "optimizer")
"""The disjoint parts of a chart iteration, in `align_charts`'s order."""


def time_chart_parts(
    depth: np.ndarray,
    cameras: Sequence[Camera],
    points: Sequence[tuple[np.ndarray, np.ndarray]],
    config: ChartsConfig,
    *,
    warmup: int,
    repeats: int,
    seed: int,
) -> dict[str, float]:
    """Median ms of each of `CHART_PARTS` over `repeats` iterations after `warmup`.

    Args: as `align_charts` (depth [N, H, W] NaN in holes; points per view (uv [M, 2], depth [M])).
    """
    c = config
    start = np.stack([fill_depth_holes(d) for d in depth])
    extent = max(camera_extent(cameras, c.extent_margin), c.min_extent_depth_ratio * float(np.median(start)))
    scale = c.target_scale / extent
    K, w2c = camera_tensors(cameras)
    w2c[:, :3, 3] *= scale
    initial = torch.from_numpy(start * scale).float()
    chart_points = [
        ChartPoints(
            uv=torch.from_numpy(np.asarray(uv, np.float32)), depth=torch.from_numpy(np.asarray(z, np.float32) * scale)
        )
        for uv, z in points
    ]
    model = ChartDeformation(
        initial, K,
        grid_resolutions=c.grid_resolutions, features_per_grid=c.features_per_grid, depth_bins=c.depth_bins,
        mlp_layers=c.mlp_layers, mlp_width=c.mlp_width, init_range=c.init_range,
        deformation_radius=c.deformation_radius_factor * c.target_scale,
        generator=torch.Generator().manual_seed(seed),
    )  # fmt: skip
    groups = model.parameter_groups()
    optimizer = torch.optim.Adam(
        [
            {"params": groups["encodings"], "lr": c.encodings_lr},
            {"params": groups["mlp"], "lr": c.mlp_lr},
            {"params": groups["confidence"], "lr": c.confidence_lr},
        ],
        eps=1e-15,
    )
    initial_structure = chart_structure(initial, K)
    matches = initial_matches(initial, K, w2c, c.attraction_threshold * c.target_scale)
    projection = pair_projection(K, w2c, initial.shape[1], initial.shape[2], initial.dtype)
    samples: dict[str, list[float]] = {name: [] for name in CHART_PARTS}
    for iteration in range(1, warmup + repeats + 1):
        t0 = time.perf_counter()
        state = model()
        t1 = time.perf_counter()
        fit = sparse_fit_loss(state.depth, state.confidence, chart_points, c.confidence_weighting)
        t2 = time.perf_counter()
        structure = chart_structure(state.depth, K)
        t3 = time.perf_counter()
        normal = normal_structure_loss(structure, initial_structure)
        curvature = curvature_structure_loss(structure, initial_structure)
        t4 = time.perf_counter()
        alignment = alignment_loss(state.depth, K, w2c, matches, projection) if len(cameras) > 1 else state.depth.sum() * 0.0
        total = fit + c.normal_weight * normal + c.curvature_weight * curvature + c.alignment_weight * alignment
        t5 = time.perf_counter()
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        t6 = time.perf_counter()
        optimizer.step()
        t7 = time.perf_counter()
        if iteration > warmup:
            stamps = (t0, t1, t2, t3, t4, t5, t6, t7)
            for name, a, b in zip(CHART_PARTS, stamps[:-1], stamps[1:], strict=True):
                samples[name].append(b - a)
    return {name: median_ms(values) for name, values in samples.items()}


def time_chart_whole(
    depth: np.ndarray,
    cameras: Sequence[Camera],
    points: Sequence[tuple[np.ndarray, np.ndarray]],
    config: ChartsConfig,
    *,
    warmup: int,
    repeats: int,
    seed: int,
) -> float:
    """Median ms of a real `align_charts` iteration (warmup + repeats + 1 iterations run)."""
    stamps: list[float] = []
    run = config.model_copy(update={"iterations": warmup + repeats + 1, "history_interval": 1})
    align_charts(depth, cameras, points, run, seed=seed,
                 progress=lambda fraction, message: stamps.append(time.perf_counter()))  # fmt: skip
    # stamps[i] ends iteration i + 1; the first iteration also carries the set-up and is never used.
    return median_ms(np.diff(stamps).tolist()[warmup:])


def chart_summary(parts: dict[str, float], iteration_ms: float) -> dict[str, Any]:
    total = round(sum(parts[name] for name in CHART_PARTS), 3)
    return {
        "parts_ms": parts,
        "parts_sum_ms": total,
        "iteration_ms": iteration_ms,
        "parts_sum_over_iteration": round(total / iteration_ms, 3),
    }
