"""`g4splat bench depth`: accuracy of the geometry front-end on procedural rooms.

For each `kind:seed` scene and each depth backend: run the `pm` stages up to `planes`
(ingest, poses, points, depth_init, charts, planes) under `WORK/runs/` (resumable), then compare
at the training views, against the scene's gt/depth, the backend's raw depth (metric backends
only), the depth aligned to the sparse points, the chart depth and the plane-aware depth:
AbsRel, delta < 1.25 and coverage, the chart and plane-aware depth also split into the pixels
whose initial depth was measured and those the chart filled in. A picture per scene and backend
(`WORK/sheets/`, see `_depth_sheet`) shows where each is wrong. A backend that cannot run here
(no weights) is reported absent.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from g4splat.bench._output import emit
from g4splat.bench.recon import DEFAULT_SCENES, add_split_argument, ensure_split_scene, parse_scenes, split_suffix
from g4splat.core.errors import UserError
from g4splat.depth_init.config import DepthBackendKind

DEFAULT_BACKENDS = "mvs,depth_anything_v2"


def register(subparsers: argparse._SubParsersAction) -> None:
    from g4splat_shared.enums import Preset

    parser = subparsers.add_parser("depth", help="initial, aligned and chart depth against ground truth")
    parser.add_argument("--scenes", default=DEFAULT_SCENES, help=f"kind:seed list (default {DEFAULT_SCENES})")
    parser.add_argument("--backends", default=DEFAULT_BACKENDS, help=f"depth backends (default {DEFAULT_BACKENDS})")
    parser.add_argument("--preset", choices=[p.value for p in Preset], default=Preset.CPU.value)
    parser.add_argument("--views", type=int, help="training views (default: the scene's split.json, 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the stages (default 0)")
    parser.add_argument("--work", type=Path, default=Path("out/bench_depth"), help="scenes and runs folder")
    add_split_argument(parser)
    parser.set_defaults(func=run)


def parse_backends(text: str) -> list[DepthBackendKind]:
    """'mvs,depth_anything_v2' -> the backends, AUTO refused (the bench names what it measures)."""
    backends = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        try:
            kind = DepthBackendKind(item)
        except ValueError:
            kind = DepthBackendKind.AUTO
        if kind is DepthBackendKind.AUTO:
            choices = ", ".join(k.value for k in DepthBackendKind if k is not DepthBackendKind.AUTO)
            raise UserError(f"unknown depth backend {item!r}; choose from {choices}", code="bad_backends")
        backends.append(kind)
    if not backends:
        raise UserError("--backends lists no backend", code="bad_backends")
    return backends


def _metrics(pred: np.ndarray, gt: np.ndarray) -> dict[str, float] | None:
    from g4splat.eval.depth_metrics import depth_metrics

    m = depth_metrics(pred, gt)
    if m is None:
        return None
    return {"abs_rel": m.abs_rel, "delta_1_25_pct": m.delta_1_25_pct, "gt_coverage": m.gt_coverage}


def _at_size(depth: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    import torch

    from g4splat.depth_init.resample import resample_depth

    t = torch.from_numpy(np.asarray(depth, dtype=np.float32))
    resized, _ = resample_depth(t, torch.ones_like(t), shape[1], shape[0])
    return resized.numpy()


def nearest_at_size(values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A label-like map [h, w, ...] (masks, source codes) at [H, W] = `shape`, nearest pixel centre."""
    from g4splat.depth_init.resample import nearest_resample

    return nearest_resample(values, shape[1], shape[0])


SUPERVISING_SOURCES = ("PLANE", "CHART", "INITIAL", "LAYOUT", "NEAR_MEASURED")


def _within(depth: np.ndarray | None, mask: np.ndarray) -> np.ndarray | None:
    return None if depth is None else np.where(mask, depth, np.nan)


def view_errors(
    gt: np.ndarray,
    raw: np.ndarray | None,
    aligned: np.ndarray,
    chart: np.ndarray | None,
    measured: np.ndarray | None = None,
    plane_aware: np.ndarray | None = None,
    source: np.ndarray | None = None,
) -> dict[str, Any]:
    """Errors of one view's depths (any sizes; resampled to the ground truth's) against `gt`.

    Args:
        gt: [H, W] ground-truth z-depth (0 = unknown).
        raw: the backend's metric depth, or None for a relative (disparity) backend.
        aligned: the depth aligned to the sparse points (NaN = none).
        chart: the chart depth (dense), or None for a view without a chart.
        measured: the chart's bool map of measured (not filled) initial depth, or None.
        plane_aware: the planes stage's depth (NaN = invalid), or None without planes.
        source: its DepthSource map (same size), or None.
    Returns:
        {'raw', 'aligned', 'chart', 'chart_on_aligned_pixels', 'plane_aware', 'chart_measured',
        'chart_filled', 'plane_aware_measured', 'plane_aware_filled', 'plane_aware_supervised'}:
        each AbsRel, delta < 1.25 (%) and ground-truth coverage, or None when nothing is
        comparable. `chart_measured` is what supervises the `matcha` rows and
        `plane_aware_supervised` (every source but FILLED) what supervises the `pm` rows, and
        `plane_aware_<source>` splits it by where each pixel came from (plane, chart, initial,
        layout); their `gt_coverage` is the share of the view's pixels each supervises.
    """
    from g4splat.planes.plane_depth import DepthSource

    shape = gt.shape
    aligned_full = _at_size(aligned, shape)
    chart_full = _at_size(chart, shape) if chart is not None else None
    plane_full = _at_size(plane_aware, shape) if plane_aware is not None else None
    measured_full = nearest_at_size(measured, shape).astype(bool) if measured is not None else None
    source_full = nearest_at_size(source, shape) if source is not None else None
    supervised = source_full != DepthSource.FILLED if source_full is not None else None

    def score(depth: np.ndarray | None) -> dict[str, float] | None:
        return _metrics(depth, gt) if depth is not None else None

    def split(depth: np.ndarray | None, mask: np.ndarray | None) -> dict[str, float] | None:
        return score(_within(depth, mask)) if mask is not None else None

    return {
        "raw": score(_at_size(raw, shape) if raw is not None else None),
        "aligned": score(aligned_full),
        "chart": score(chart_full),
        "chart_on_aligned_pixels": score(_within(chart_full, np.isfinite(aligned_full))),
        "plane_aware": score(plane_full),
        "chart_measured": split(chart_full, measured_full),
        "chart_filled": split(chart_full, None if measured_full is None else ~measured_full),
        "plane_aware_measured": split(plane_full, measured_full),
        "plane_aware_filled": split(plane_full, None if measured_full is None else ~measured_full),
        "plane_aware_supervised": split(plane_full, supervised),
        **{
            f"plane_aware_{kind.name.lower()}": split(plane_full, None if source_full is None else source_full == kind)
            for kind in (DepthSource[name] for name in SUPERVISING_SOURCES)
        },
    }


def _mean(per_view: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in per_view[0]:
        present = [v[key] for v in per_view if v[key] is not None]
        out[key] = {m: float(np.mean([p[m] for p in present])) for m in present[0]} if present else None
    return out


def run_front_end(scene: Path, out: Path, backend: DepthBackendKind, args: argparse.Namespace):
    """Run the pm stages up to planes; returns the manifest."""
    from g4splat_shared.enums import Method, Preset

    from g4splat.core.settings import Settings
    from g4splat.job.context import JobContext
    from g4splat.job.progress_bar import TqdmProgress
    from g4splat.job.runner import run_stages
    from g4splat.methods.reconstruct import job_config
    from g4splat.methods.registry import stages_for

    config = job_config(
        Preset(args.preset),
        views=args.views,
        overrides={"depth_init": {"backend": backend.value}},
        weights_dir=Settings().configured_weights_dir(),
    )
    stages = stages_for(Method.PM)
    names = [s.name for s in stages]
    ctx = JobContext(
        scene_dir=scene.resolve(),
        out_dir=out.resolve(),
        config=config,
        method=Method.PM,
        preset=Preset(args.preset),
        seed=args.seed,
        progress=TqdmProgress(),
    )
    return run_stages(ctx, stages[: names.index("planes") + 1])


def backend_absent(backend: DepthBackendKind, preset: str) -> str | None:
    """Why `backend` cannot run here, or None when it can."""
    from g4splat_shared.enums import Preset

    from g4splat.core.settings import Settings
    from g4splat.depth_init.depth_anything import WEIGHTS_SUBDIR, weights_folder
    from g4splat.depth_init.select import configured_weights_dir
    from g4splat.methods.reconstruct import job_config

    if backend is not DepthBackendKind.DEPTH_ANYTHING_V2:
        return None
    weights = configured_weights_dir(job_config(Preset(preset), weights_dir=Settings().configured_weights_dir()).depth_init)
    if weights_folder(weights) is None:
        return f"no weights at {weights / WEIGHTS_SUBDIR if weights else '$G4SPLAT_WEIGHTS_DIR/' + WEIGHTS_SUBDIR}"
    return None


def scene_backend_result(scene: Path, out: Path, manifest: Any, sheet: Path | None = None) -> dict[str, Any]:
    """Per-view and mean errors of one finished front-end run; the picture goes to `sheet`."""
    from g4splat_shared.scene_io import load_scene, read_rgb

    from g4splat.bench._depth_sheet import SheetRow, depth_error_sheet
    from g4splat.charts.chart_set import ChartSet
    from g4splat.depth_init.backend import DepthKind
    from g4splat.depth_init.files import InitialDepths
    from g4splat.job.layout import planes_published
    from g4splat.planes.files import load_plane_depths
    from g4splat.poses.views import PosedViews

    gt_scene = load_scene(scene)
    initial = InitialDepths.load(out)
    charts = {c.name: c for c in ChartSet.load(out).charts}
    planes = load_plane_depths(out) if planes_published(out) else {}
    images = {v.name: v.image_path for v in PosedViews.load(out).train}
    per_view, rows = {}, []
    for view in initial.views:
        gt = gt_scene.read_gt_depth(view.name)
        if gt is None:
            continue
        raw = view.estimate.values if view.estimate.kind is DepthKind.DEPTH else None
        chart = charts.get(view.name)
        plane = planes.get(view.name)
        per_view[view.name] = view_errors(
            gt,
            raw,
            view.aligned.depth,
            chart.depth if chart else None,
            measured=chart.measured if chart else None,
            plane_aware=plane.depth if plane else None,
            source=plane.source if plane else None,
        )
        image = read_rgb(images[view.name])
        rows.append(
            SheetRow(
                name=Path(view.name).stem,
                image=nearest_at_size(image, gt.shape),
                gt=gt,
                chart=_at_size(chart.depth, gt.shape) if chart else None,
                plane_aware=_at_size(plane.depth, gt.shape) if plane else None,
                source=nearest_at_size(plane.source, gt.shape) if plane else None,
            )
        )
    if not per_view:
        raise UserError(f"scene {scene} has no gt/depth for its training views", code="no_ground_truth")
    if sheet is not None:
        sheet.parent.mkdir(parents=True, exist_ok=True)
        depth_error_sheet(rows).save(sheet)
    seconds = {s.name: s.seconds for s in manifest.stages if s.name in ("depth_init", "charts", "planes")}
    return {
        "mean": _mean(list(per_view.values())),
        "views": per_view,
        "stage_seconds": seconds,
        "sheet": str(sheet) if sheet is not None else None,
    }


def run(args: argparse.Namespace) -> int:
    scenes = parse_scenes(args.scenes)
    backends = parse_backends(args.backends)
    results = []
    for kind, seed in scenes:
        label = f"{kind}:{seed}"
        scene = ensure_split_scene(args.work, kind, seed, args.split)
        for backend in backends:
            absent = backend_absent(backend, args.preset)
            if absent:
                results.append({"scene": label, "backend": backend.value, "absent": absent})
                continue
            print(f"bench depth: {label} {backend.value}", file=sys.stderr, flush=True)
            views = f"-v{args.views}" if args.views else ""
            split = split_suffix(args.split)
            out = args.work / "runs" / f"{kind}-{seed}{split}-{backend.value}-{args.preset}{views}-s{args.seed}"
            manifest = run_front_end(scene, out, backend, args)
            sheet = args.work / "sheets" / f"{out.name}.png"
            results.append(
                {"scene": label, "backend": backend.value, **scene_backend_result(scene, out, manifest, sheet)}
            )
    emit(
        "depth",
        results,
        preset=args.preset,
        views=args.views or 5,
        split=args.split,
        backends=[b.value for b in backends],
    )
    return 0
