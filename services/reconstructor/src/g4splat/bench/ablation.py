"""`g4splat bench ablation`: the paper's ablation rows on procedural rooms, side by side.

Each method runs on each `kind:seed` room through `bench.recon`'s scene and result code (same
scene folders, resumable runs); the JSON gives per method the per-scene figures, their means,
the number of fitted planes and the time per stage, and a table in the layout of G4Splat's
ablation table (Table 3: rows are the components, columns the geometry and rendering metrics)
goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from g4splat_shared.enums import InpainterBackend, Method, Preset

from g4splat.bench._output import emit
from g4splat.bench.recon import (
    DEFAULT_SCENES,
    add_split_argument,
    ensure_split_scene,
    mean_of,
    parse_scenes,
    scene_result,
    split_suffix,
)
from g4splat.core.errors import UserError

DEFAULT_METHODS = "matcha,gp,pm,pm_gp,g4splat"
"""The paper's five ablation rows (Table 3): none, GP, PM, PM + GP, PM + GP + PP."""
DEFAULT_INPAINTER = InpainterBackend.OPENCV
"""The inpainting rows' backend unless --inpainter says otherwise: weight-free, runs anywhere."""

ROW_LABELS = {
    Method.TWO_DGS: "2DGS (no prior)",
    Method.MATCHA: "none (MAtCha)",
    Method.GP: "GP",
    Method.PM: "PM",
    Method.PM_GP: "PM + GP",
    Method.G4SPLAT: "PM + GP + PP",
}
"""Row names of the paper's ablation table; MAtCha is its row without any G4Splat component."""

TABLE_COLUMNS = (
    # The area-uniform samples protocol: the reference protocol measures on mesh vertices,
    # and the procedural rooms' ground truth is a few large triangles (box corners only).
    ("CD cm", "samples.chamfer_cm", 2),
    ("F-score", "samples.fscore_pct", 1),
    ("NC", "samples.normal_consistency", 3),
    # Normal accuracy of the mesh where it is within the F-score threshold: its shape, not its extent.
    ("NC near", "samples.normal_accuracy_near", 3),
    # Mesh area beyond the room's walls (floaters, surfaces fused behind a wall).
    ("out %", "samples.area_outside_room_pct", 1),
    ("PSNR", "psnr_db", 2),
    ("SSIM", "ssim", 3),
    ("AbsRel", "depth_abs_rel", 3),
    ("planes", "planes", 0),
    ("views+", "generated_views", 0),
    ("time s", "total_seconds", 0),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("ablation", help="the paper's ablation rows on procedural rooms")
    parser.add_argument("--methods", default=DEFAULT_METHODS, help=f"comma-separated methods (default {DEFAULT_METHODS})")
    parser.add_argument("--scenes", default=DEFAULT_SCENES, help=f"kind:seed list (default {DEFAULT_SCENES})")
    parser.add_argument("--preset", choices=[p.value for p in Preset], default=Preset.CPU.value)
    parser.add_argument("--views", type=int, help="training views (default: the scene's split.json, 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the reconstructions (default 0)")
    parser.add_argument(
        "--inpainter",
        choices=[b.value for b in InpainterBackend],
        default=DEFAULT_INPAINTER.value,
        help=f"backend of the methods that inpaint (default {DEFAULT_INPAINTER.value})",
    )
    parser.add_argument(
        "--work",
        type=Path,
        default=Path("out/bench_recon"),
        help="scenes and runs folder (default: bench recon's, so finished runs are shared)",
    )
    add_split_argument(parser)
    parser.add_argument(
        "--no-observed-limit",
        dest="observed_limit",
        action="store_false",
        help="leave out the observed-limit row (the training views' ground-truth depth fused and evaluated)",
    )
    parser.set_defaults(func=run)


def observed_limit_row(args: argparse.Namespace, scenes: list[tuple[str, int]], preset: Preset) -> dict[str, Any]:
    """The observed-limit row (`g4splat.bench._observed_limit`) over `scenes`, beside the methods."""
    from g4splat.bench._observed_limit import ROW_LABEL, observed_limit_run
    from g4splat.bench.recon import MESH_KEYS
    from g4splat.methods.reconstruct import job_config

    config = job_config(preset, views=args.views)
    results = []
    for kind, seed in scenes:
        scene = ensure_split_scene(args.work, kind, seed, args.split)
        print(f"bench ablation: observed limit on {kind}:{seed}", file=sys.stderr, flush=True)
        out = args.work / "runs" / f"{kind}-{seed}{split_suffix(args.split)}-observed-{preset.value}-s{args.seed}"
        metrics = observed_limit_run(scene, out, config, args.seed)
        result: dict[str, Any] = {"scene": f"{kind}:{seed}", "out": str(out)}
        for protocol, mesh in (metrics.get("mesh") or {}).items():
            for key in MESH_KEYS:
                result[f"{protocol}.{key}"] = (mesh or {}).get(key)
        results.append(result)
    mean = mean_of([{k: v for k, v in r.items() if k not in ("scene", "out")} for r in results])
    return {"label": ROW_LABEL, "mean": mean, "scenes": results}


def parse_methods(text: str) -> list[Method]:
    """'2dgs,pm' -> [Method.TWO_DGS, Method.PM], refusing unknown names."""
    methods = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        try:
            methods.append(Method(item))
        except ValueError:
            names = ", ".join(m.value for m in Method)
            raise UserError(f"unknown method {item!r}; choose from {names}", code="bad_methods") from None
    if not methods:
        raise UserError("--methods lists no method", code="bad_methods")
    return methods


def plane_count(out_dir: Path) -> int | None:
    """Fitted global planes in OUT/planes.json, None for methods without planes."""
    path = out_dir / "planes.json"
    if not path.exists():
        return None
    return len(json.loads(path.read_text())["planes"])


def generated_view_count(out_dir: Path) -> int:
    """Views the generative loops of the run in `out_dir` inpainted and trained on."""
    from g4splat.generative.files import generated_views

    return len(generated_views(out_dir))


def format_table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    """A fixed-width table: one row per method (its means), the columns of TABLE_COLUMNS."""
    header = f"{'method':<18}" + "".join(f"{name:>10}" for name, _, _ in TABLE_COLUMNS)
    lines = [header, "-" * len(header)]
    for label, mean in rows:
        cells = []
        for _, key, digits in TABLE_COLUMNS:
            value = mean.get(key)
            cells.append(f"{value:>10.{digits}f}" if isinstance(value, int | float) else f"{'-':>10}")
        lines.append(f"{label:<18}" + "".join(cells))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from g4splat.core.settings import Settings
    from g4splat.inpaint.client import in_process_client
    from g4splat.job.progress_bar import TqdmProgress
    from g4splat.methods.reconstruct import run_reconstruction
    from g4splat.methods.registry import INPAINTING_METHODS, stages_for

    methods = parse_methods(args.methods)
    scenes = parse_scenes(args.scenes)
    for method in methods:
        stages_for(method)  # refuse a method that is not available before running anything
    preset = Preset(args.preset)
    inpainter = InpainterBackend(args.inpainter)
    weights_dir = Settings().configured_weights_dir()
    inpaint_client = in_process_client(weights_dir)
    by_method: dict[str, Any] = {}
    for method in methods:
        results = []
        for kind, seed in scenes:
            label = f"{kind}:{seed}"
            print(f"bench ablation: {method.value} on {label}", file=sys.stderr, flush=True)
            start = time.perf_counter()
            scene = ensure_split_scene(args.work, kind, seed, args.split)
            scene_seconds = time.perf_counter() - start
            views = f"-v{args.views}" if args.views else ""
            # Runs with another inpainter are other runs: the loops keep their completions.
            backend = f"-{inpainter.value}" if method in INPAINTING_METHODS else ""
            split = split_suffix(args.split)
            out = args.work / "runs" / f"{kind}-{seed}{split}-{method.value}{backend}-{preset.value}{views}-s{args.seed}"
            manifest = run_reconstruction(
                scene,
                out,
                method=method,
                preset=preset,
                seed=args.seed,
                views=args.views,
                inpainter=inpainter if method in INPAINTING_METHODS else None,
                progress=TqdmProgress(),
                inpaint_client=inpaint_client,
                weights_dir=weights_dir,
            )
            result = {"scene": label, "out": str(out), "scene_seconds": scene_seconds, **scene_result(out, manifest)}
            result["planes"] = plane_count(out)
            result["generated_views"] = generated_view_count(out) if method in INPAINTING_METHODS else None
            results.append(result)
        mean = mean_of([{k: v for k, v in r.items() if k not in ("scene", "out")} for r in results])
        by_method[method.value] = {"label": ROW_LABELS[method], "mean": mean, "scenes": results}
    if args.observed_limit:
        by_method["observed_limit"] = observed_limit_row(args, scenes, preset)
    print(format_table([(v["label"], v["mean"]) for v in by_method.values()]), file=sys.stderr, flush=True)
    emit(
        "ablation",
        by_method,
        preset=preset.value,
        views=args.views or 5,
        split=args.split,
        scenes=[f"{k}:{s}" for k, s in scenes],
    )
    return 0
