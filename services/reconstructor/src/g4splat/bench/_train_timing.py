"""Timing of one surfel-training iteration, part by part and as `train_surfels` runs it.

The parts call the trainer's own functions in the trainer's order (`train.trainer`'s loop
body): render, `compute_losses`, backward, the densification statistics, the Adam step. The
whole step is the real loop: `train_surfels` runs, and the time between two consecutive polls
of its `should_stop` is one iteration. The schedule is pinned (`bench_config`) so that every
iteration does the same work: the regularisers on from the start, densification statistics
gathered but no clone/split/prune, no opacity reset, full SH degree throughout.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from g4splat.render import RasterConfig, ScreenGradScale
from g4splat.render.surfel_model import SurfelModel
from g4splat.render.views import TrainView
from g4splat.train.config import TrainConfig
from g4splat.train.densify import DensificationStats
from g4splat.train.optim import SurfelOptimizer, scene_extent
from g4splat.train.trainer import _prepare, _render, compute_losses, train_surfels

PARTS = ("render", "losses", "backward", "densify_stats", "optimizer")
"""The disjoint parts of an iteration, in the trainer's order; they add up to the iteration."""

_NEVER = 10**9
"""An iteration count no bench run reaches (for schedule events that must not happen)."""


def bench_config(base: TrainConfig, iterations: int, *, structure: bool) -> TrainConfig:
    """`base` with a schedule in which every one of `iterations` iterations does the same work.

    Distortion and normal consistency (and with `structure` the depth-order term) act from
    the first iteration; densification statistics are gathered every iteration but the surfel
    set never changes; the SH degree stays where the model has it; no loss history is taken.
    """
    order = ((0, base.depth_order_schedule[0][1]),) if base.depth_order_schedule else ()
    return base.model_copy(
        update={
            "iterations": iterations,
            "distortion_from": 0,
            "normal_consistency_from": 0,
            "structure_enabled": structure,
            "depth_order_schedule": order,
            "densify_from": 0,
            "densify_until": _NEVER,
            "densification_interval": _NEVER,
            "opacity_reset_interval": _NEVER,
            "sh_increase_interval": _NEVER,
            "history_interval": _NEVER,
        }
    )


def median_ms(samples: list[float]) -> float:
    return round(1e3 * statistics.median(samples), 3)


def time_parts(
    make_model: Callable[[], SurfelModel],
    view: TrainView,
    config: TrainConfig,
    raster: RasterConfig,
    *,
    warmup: int,
    repeats: int,
    seed: int,
) -> dict[str, float]:
    """Median seconds->ms of each of `PARTS` over `repeats` iterations (after `warmup`)."""
    model = make_model()
    device = model.means.device
    pv = _prepare(view, device)
    extent = scene_extent(np.stack([view.camera.center]), margin=config.extent_margin,
                          points=model.means.detach().cpu().numpy())  # fmt: skip
    background = torch.tensor(config.background, dtype=torch.float32, device=device)
    optimizer = SurfelOptimizer(model, config, extent)
    stats = DensificationStats(model.num_surfels, device=device)
    generator = torch.Generator(device=device).manual_seed(seed)
    samples: dict[str, list[float]] = {name: [] for name in PARTS}
    for it in range(1, warmup + repeats + 1):
        optimizer.set_step(it)
        t0 = time.perf_counter()
        out = _render(model, pv, background, raster)
        t1 = time.perf_counter()
        terms = compute_losses(out, pv.view, pv.supervision, model, it, config, extent, generator)
        t2 = time.perf_counter()
        terms.total.backward()
        t3 = time.perf_counter()
        with torch.no_grad():
            stats.accumulate(out.densification_signal(ScreenGradScale.REFERENCE_2DGS), out.radii)
            t4 = time.perf_counter()
            optimizer.step()
            optimizer.zero_grad()
        t5 = time.perf_counter()
        if it > warmup:
            for name, seconds in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=True):
                samples[name].append(seconds)
    return {name: median_ms(values) for name, values in samples.items()}


def time_whole(
    make_model: Callable[[], SurfelModel],
    view: TrainView,
    config: TrainConfig,
    raster: RasterConfig,
    *,
    warmup: int,
    repeats: int,
    seed: int,
) -> float:
    """Median ms of a real `train_surfels` iteration (`config.iterations` must be warmup + repeats + 1)."""
    stamps: list[float] = []

    def poll() -> bool:
        stamps.append(time.perf_counter())
        return False

    train_surfels(make_model(), [view], config, seed=seed, raster=raster, should_stop=poll)
    # stamps[i] is taken as iteration i + 1 starts, so consecutive stamps bracket one iteration.
    durations = np.diff(stamps).tolist()[warmup:]
    if len(durations) < repeats:
        raise RuntimeError(f"train_surfels ran {len(stamps)} iterations, expected {warmup + repeats + 1}")
    return median_ms(durations)


def time_raster(
    make_model: Callable[[], SurfelModel],
    view: TrainView,
    config: TrainConfig,
    raster: RasterConfig,
    weights: list[float],
    *,
    warmup: int,
    repeats: int,
) -> float:
    """Median ms of the rasterizer's forward+backward alone: the trainer's render of `view`
    and a loss that touches every output (as `bench raster`), gradients then cleared."""
    from g4splat.bench.raster import touch_outputs

    model = make_model()
    pv = _prepare(view, model.means.device)
    background = torch.tensor(config.background, dtype=torch.float32)
    samples = []
    for i in range(warmup + repeats):
        t0 = time.perf_counter()
        touch_outputs(_render(model, pv, background, raster), weights).backward()
        model.zero_grad(set_to_none=True)
        if i >= warmup:
            samples.append(time.perf_counter() - t0)
    return median_ms(samples)


def time_component(forward: Callable[[], torch.Tensor], *, warmup: int, repeats: int) -> dict[str, float]:
    """Median ms of `forward()` (a scalar with a graph) and of its backward."""
    fwd, bwd = [], []
    for i in range(warmup + repeats):
        t0 = time.perf_counter()
        value = forward()
        t1 = time.perf_counter()
        value.backward()
        t2 = time.perf_counter()
        if i >= warmup:
            fwd.append(t1 - t0)
            bwd.append(t2 - t1)
    return {"forward_ms": median_ms(fwd), "backward_ms": median_ms(bwd)}


def summary(parts: dict[str, float], iteration_ms: float, raster_ms: float) -> dict[str, Any]:
    """The checks of one configuration: parts' sum against the whole, and the headline ratio."""
    total = round(sum(parts[name] for name in PARTS), 3)
    return {
        "parts_ms": parts,
        "parts_sum_ms": total,
        "iteration_ms": iteration_ms,
        "parts_sum_over_iteration": round(total / iteration_ms, 3),
        "iteration_over_raster": round(iteration_ms / raster_ms, 3),
    }
