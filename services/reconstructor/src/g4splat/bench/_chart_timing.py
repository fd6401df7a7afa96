"""Timing of one chart-alignment iteration, part by part and as `align_charts` runs it.

The parts are those `charts.align_charts.chart_step` marks, in the step `align_charts` runs:
the deformation model's forward, the sparse fit, the charts' structure (normals and curvature
from depth) and its two losses, the mutual alignment, the backward and the Adam step. The
whole iteration is the real function: with `history_interval` 1 its `progress` is called at
the end of every iteration, so two consecutive calls bracket one iteration.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.bench._train_timing import median_ms
from g4splat.charts.align_charts import CHART_PARTS, align_charts, chart_step, prepare_charts
from g4splat.charts.config import ChartsConfig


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
    problem = prepare_charts(depth, cameras, points, config, seed=seed)
    samples: dict[str, list[float]] = {name: [] for name in CHART_PARTS}
    for iteration in range(1, warmup + repeats + 1):
        stamps = [time.perf_counter()]
        chart_step(problem, mark=lambda part, stamps=stamps: stamps.append(time.perf_counter()))
        if iteration > warmup:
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
