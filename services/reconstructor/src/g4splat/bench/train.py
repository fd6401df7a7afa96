"""`g4splat bench train`: where a training iteration's time goes, next to the rasterizer's own.

At one image size and surfel count (default: the `cpu` preset's 320x240 and about 10k
surfels) it times, on the native CPU rasterizer:

- raster: the rasterizer's forward+backward alone (the trainer's render, a loss touching every
  output, backward);
- per loss configuration (`2dgs`: RGB L1+SSIM, distortion, normal consistency; `structure`:
  plus MAtCha's structure and depth-order terms on a view with depth; `generated`: a generated
  view as the generative loop adds it, RGB weight 0.01, given depth and normals), the parts of
  an iteration (render, losses, backward, densification statistics, optimiser step) and the
  real `train_surfels` iteration; their ratio iteration/raster is the headline figure;
- components: SSIM and normals-from-depth alone, forward and backward (the first lies inside
  `losses` and `backward`, the second inside `render` and `backward`);
- charts: one chart-alignment iteration at the `cpu` preset's chart resolution, by part and whole.

Every figure is a median over `--iterations` repeats after `--warmup` untimed ones. `--only
train` or `--only charts` times one section alone.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from g4splat.bench._output import emit
from g4splat.core.errors import UserError

if TYPE_CHECKING:
    from g4splat.charts.config import ChartsConfig
    from g4splat.render.surfel_model import SurfelModel

CONFIGURATIONS = ("2dgs", "structure", "generated")
SECTIONS = ("train", "charts")
_CHART_VIEWS = 5
_CHART_SCENE_SURFELS = 20_000
_CHART_POINTS_PER_VIEW = 300


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train", help="a training iteration's parts vs the rasterizer alone, and a chart iteration"
    )
    parser.add_argument("--width", type=int, default=320, help="image width (default 320, the cpu preset's)")
    parser.add_argument("--height", type=int, default=240, help="image height (default 240)")
    parser.add_argument("--surfels", type=int, default=10_000, help="surfel count (default 10000)")
    parser.add_argument("--iterations", type=int, default=5, help="timed repeats per figure (median)")
    parser.add_argument("--warmup", type=int, default=1, help="untimed repeats first")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.add_argument(
        "--chart-resolution", type=int, default=0, help="charts' longer side in pixels (0: the cpu preset's)"
    )
    parser.add_argument(
        "--only", choices=SECTIONS, default=None, help="time only this section (train: raster, configurations, "
        "components; charts: the chart iteration); default both"
    )
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if min(args.width, args.height, args.surfels, args.iterations) < 1 or min(args.warmup, args.threads) < 0:
        raise UserError(
            "--width, --height, --surfels and --iterations must be >= 1, --warmup and --threads >= 0",
            "bad_bench_args",
        )
    if args.chart_resolution < 0 or 0 < args.chart_resolution < 8:
        raise UserError("--chart-resolution must be 0 (the preset's) or at least 8", "bad_bench_args")
    import torch

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    settings = {
        "width": args.width,
        "height": args.height,
        "surfels": args.surfels,
        "iterations": args.iterations,
        "warmup": args.warmup,
        "seed": args.seed,
        "torch_threads": torch.get_num_threads(),
        "backend": "cpu",
        "sections": list(SECTIONS) if args.only is None else [args.only],
    }
    results = measure(
        args.width, args.height, args.surfels,
        warmup=args.warmup, repeats=args.iterations, seed=args.seed, chart_resolution=args.chart_resolution,
        sections=settings["sections"],
    )  # fmt: skip
    emit("train", results, out=args.out, settings=settings)
    return 0


def measure(
    width: int,
    height: int,
    surfels: int,
    *,
    warmup: int,
    repeats: int,
    seed: int,
    chart_resolution: int = 0,
    sections: Sequence[str] = SECTIONS,
) -> dict[str, Any]:
    """The benchmark's results (see the module docstring); times in ms. `chart_resolution` 0
    keeps the cpu preset's chart resolution; `sections` picks among `SECTIONS` (the results
    hold only their keys)."""
    from g4splat.config.presets import resolve_config

    preset = resolve_config("cpu")
    results: dict[str, Any] = {}
    if "train" in sections:
        results.update(_measure_train(width, height, surfels, warmup=warmup, repeats=repeats, seed=seed))
    if "charts" in sections:
        charts = preset.charts
        if chart_resolution:
            charts = charts.model_copy(update={"resolution": chart_resolution})
        results["charts"] = _measure_charts(width, height, charts, warmup=warmup, repeats=repeats, seed=seed)
    return results


def _measure_train(width: int, height: int, surfels: int, *, warmup: int, repeats: int, seed: int) -> dict[str, Any]:
    """The rasterizer alone, each loss configuration by part and whole, and the components."""
    import torch

    from g4splat.bench import _train_scene as scene
    from g4splat.bench import _train_timing as timing
    from g4splat.config.presets import resolve_config
    from g4splat.geometry.depth import surface_normals, unproject_depth
    from g4splat.render import RasterConfig
    from g4splat.render.backend_choice import resolve_raster
    from g4splat.train.ssim import ssim

    preset = resolve_config("cpu")
    raster, notes = resolve_raster(RasterConfig(backend="cpu"))
    if raster.backend != "cpu":
        raise UserError(f"bench train needs the native cpu rasterizer: {'; '.join(notes)}", "bench_backend_unavailable")
    target = scene.main_target(width, height, surfels, seed)

    def make_model() -> SurfelModel:
        return scene.model_to_train(surfels, width, height, seed, preset.train.sh_degree)

    views = {
        "2dgs": scene.train_view(target, structure=False),
        "structure": scene.train_view(target, structure=True),
        "generated": scene.train_view(
            target, structure=True, weight=preset.generative.generated_rgb_weight, given_normals=True
        ),
    }
    weights = (torch.rand(6, generator=torch.Generator().manual_seed(seed)) + 0.5).tolist()
    common = {"warmup": warmup, "repeats": repeats}
    base = timing.bench_config(preset.train, warmup + repeats + 1, structure=False)
    print(f"bench train: raster {width}x{height}, {surfels} surfels", file=sys.stderr)
    raster_ms = timing.time_raster(make_model, views["2dgs"], base, raster, weights, **common)

    configurations = {}
    for name in CONFIGURATIONS:
        print(f"bench train: configuration {name}", file=sys.stderr)
        config = timing.bench_config(preset.train, warmup + repeats + 1, structure=name != "2dgs")
        parts = timing.time_parts(make_model, views[name], config, raster, seed=seed, **common)
        whole = timing.time_whole(make_model, views[name], config, raster, seed=seed, **common)
        configurations[name] = timing.summary(parts, whole, raster_ms)

    print("bench train: components", file=sys.stderr)
    rgb = target.image.clone().requires_grad_()
    reference = target.image.flip(1)
    c = preset.train
    depth = torch.nan_to_num(target.depth, nan=1.0).clone().requires_grad_()
    K = torch.as_tensor(target.camera.K, dtype=torch.float32)
    components = {
        "ssim": {
            "within": ["losses", "backward"],
            **timing.time_component(lambda: ssim(rgb, reference, window=c.ssim_window, sigma=c.ssim_sigma), **common),
        },
        "normals_from_depth": {
            "within": ["render", "backward"],
            **timing.time_component(lambda: surface_normals(unproject_depth(depth, K)).sum(), **common),
        },
    }
    return {"raster_ms": raster_ms, "configurations": configurations, "components": components}


def _measure_charts(
    width: int, height: int, charts_config: ChartsConfig, *, warmup: int, repeats: int, seed: int
) -> dict[str, Any]:
    """One chart iteration at the preset's chart resolution (longer side), views of the bench room."""
    import numpy as np
    import torch

    from g4splat.bench import _chart_timing as timing
    from g4splat.bench import _train_scene as scene

    side = charts_config.resolution
    scale = side / max(width, height)
    cw, ch = max(1, round(width * scale)), max(1, round(height * scale))
    print(f"bench train: charts {cw}x{ch}, {_CHART_VIEWS} views", file=sys.stderr)
    targets = scene.chart_targets(_CHART_VIEWS, cw, ch, _CHART_SCENE_SURFELS, seed)
    generator = torch.Generator().manual_seed(seed)
    depth = np.stack([t.depth.numpy() for t in targets])
    cameras = [t.camera for t in targets]
    points = [scene.sparse_points(t, _CHART_POINTS_PER_VIEW, generator) for t in targets]
    common = {"warmup": warmup, "repeats": repeats, "seed": seed}
    parts = timing.time_chart_parts(depth, cameras, points, charts_config, **common)
    whole = timing.time_chart_whole(depth, cameras, points, charts_config, **common)
    return {"resolution": side, "width": cw, "height": ch, "views": _CHART_VIEWS, **timing.chart_summary(parts, whole)}
