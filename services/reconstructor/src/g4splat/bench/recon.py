"""`g4splat bench recon`: reconstruct procedural rooms and report their metrics and timings.

For each `kind:seed` scene: generate it under `WORK/scenes/` (once), run the method under
`WORK/runs/` (resumable, so an interrupted benchmark continues), then read `metrics.json` and
the manifest. Prints one JSON document: per scene chamfer distance, F-score and normal
consistency (both mesh protocols), PSNR, SSIM, depth AbsRel, wall time per stage; and their means.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from g4splat_shared.enums import Method, Preset

from g4splat.bench._output import emit
from g4splat.core.errors import UserError

DEFAULT_SCENES = "living:1,office:2,bedroom:3"
MESH_KEYS = (
    "chamfer_cm", "accuracy_cm", "completeness_cm", "fscore_pct", "normal_consistency", "normal_accuracy_near",
    "area_outside_room_pct",
)  # fmt: skip


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("recon", help="reconstruct procedural rooms; metrics and stage timings")
    parser.add_argument("--method", default=Method.TWO_DGS.value, help="pipeline (default 2dgs)")
    parser.add_argument("--scenes", default=DEFAULT_SCENES, help=f"kind:seed list (default {DEFAULT_SCENES})")
    parser.add_argument("--preset", choices=[p.value for p in Preset], default=Preset.CPU.value)
    parser.add_argument("--views", type=int, help="training views (default: the scene's split.json, 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the reconstruction (default 0)")
    parser.add_argument("--work", type=Path, default=Path("out/bench_recon"), help="scenes and runs folder")
    add_split_argument(parser)
    parser.set_defaults(func=run)


def parse_scenes(text: str) -> list[tuple[str, int]]:
    """'living:1,office:2' -> [('living', 1), ('office', 2)]."""
    from g4splat.synth.config import RoomKind

    scenes = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        kind, sep, seed = item.partition(":")
        if not sep or not seed.lstrip("-").isdigit():
            raise UserError(f"--scenes expects kind:seed items, got {item!r}", code="bad_scenes")
        try:
            RoomKind(kind)
        except ValueError:
            kinds = ", ".join(k.value for k in RoomKind)
            raise UserError(f"unknown room kind {kind!r}; choose from {kinds}", code="bad_scenes") from None
        scenes.append((kind, int(seed)))
    if not scenes:
        raise UserError("--scenes lists no scene", code="bad_scenes")
    return scenes


SPLITS = ("default", "wide")
"""`--split`: the scene's split.json, or the wide split (`g4splat.synth.wide_split`)."""


def add_split_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--split",
        choices=SPLITS,
        default="default",
        help="training views: the rooms' evenly spaced split.json (default), or 'wide': five views from "
        "different corners with the least mutual overlap, same test views",
    )


def ensure_split_scene(work: Path, kind: str, seed: int, split: str) -> Path:
    """The scene folder of `kind:seed` whose split.json is `split`: the generated room itself
    for 'default'; for 'wide', `<kind>-<seed>-wide/` beside it, linking its images, poses and
    ground truth, with split-wide.json (written when missing) as split.json."""
    import shutil

    from g4splat.synth.config import SynthConfig
    from g4splat.synth.wide_split import WIDE_SPLIT_FILE, write_wide_split

    base = ensure_scene(Path(work) / "scenes" / f"{kind}-{seed}", kind, seed)
    if split == "default":
        return base
    if not (base / WIDE_SPLIT_FILE).exists():
        write_wide_split(base, SynthConfig().default_train_views)
    root = Path(work) / "scenes" / f"{kind}-{seed}-{split}"
    if (root / "scene.json").exists():
        return root
    if root.exists():
        shutil.rmtree(root)
    root.mkdir(parents=True)
    for name in ("images", "sparse", "gt"):
        (root / name).symlink_to((base / name).resolve(), target_is_directory=True)
    shutil.copyfile(base / WIDE_SPLIT_FILE, root / "split.json")
    shutil.copyfile(base / "scene.json", root / "scene.json")
    return root


def split_suffix(split: str) -> str:
    """Run-folder suffix of a split ('' for the default)."""
    return "" if split == "default" else f"-{split}"


def ensure_scene(root: Path, kind: str, seed: int) -> Path:
    """The scene folder at `root`, generated when it is not complete yet."""
    import shutil

    from g4splat.synth.generator import generate_scene
    from g4splat.synth.writer import write_scene

    if (root / "scene.json").exists():
        return root
    if root.exists():
        shutil.rmtree(root)
    write_scene(root, generate_scene(kind, seed))
    return root


def scene_result(out_dir: Path, manifest: Any) -> dict[str, Any]:
    """The figures of one finished run: metrics.json and the manifest's stage timings."""
    metrics_file = out_dir / "metrics.json"
    metrics = json.loads(metrics_file.read_text()) if metrics_file.exists() else {}
    result: dict[str, Any] = {}
    for protocol, mesh in (metrics.get("mesh") or {}).items():
        for key in MESH_KEYS:
            result[f"{protocol}.{key}"] = (mesh or {}).get(key)
    rendering = (metrics.get("rendering") or {}).get("mean") or {}
    depth = (metrics.get("depth") or {}).get("mean") or {}
    result["psnr_db"] = rendering.get("psnr_db")
    result["ssim"] = rendering.get("ssim")
    result["depth_abs_rel"] = depth.get("abs_rel")
    result["stage_seconds"] = {s.name: s.seconds for s in manifest.stages}
    result["total_seconds"] = sum(s.seconds or 0.0 for s in manifest.stages)
    return result


def mean_of(results: list[dict[str, Any]]) -> dict[str, float | None]:
    keys = [k for k, v in results[0].items() if not isinstance(v, dict)]
    out: dict[str, float | None] = {}
    for key in keys:
        values = [r[key] for r in results if isinstance(r.get(key), int | float)]
        out[key] = sum(values) / len(values) if values else None
    return out


def run(args: argparse.Namespace) -> int:
    from g4splat.core.settings import Settings
    from g4splat.inpaint.client import in_process_client
    from g4splat.job.progress_bar import TqdmProgress
    from g4splat.methods.reconstruct import run_reconstruction

    scenes = parse_scenes(args.scenes)
    method, preset = Method(args.method), Preset(args.preset)
    weights_dir = Settings().configured_weights_dir()
    inpaint_client = in_process_client(weights_dir)
    results = []
    for kind, seed in scenes:
        label = f"{kind}:{seed}"
        print(f"bench recon: {label}", file=sys.stderr, flush=True)
        start = time.perf_counter()
        scene = ensure_split_scene(args.work, kind, seed, args.split)
        scene_seconds = time.perf_counter() - start
        views = f"-v{args.views}" if args.views else ""
        split = split_suffix(args.split)
        out = args.work / "runs" / f"{kind}-{seed}{split}-{method.value}-{preset.value}{views}-s{args.seed}"
        manifest = run_reconstruction(
            scene,
            out,
            method=method,
            preset=preset,
            seed=args.seed,
            views=args.views,
            progress=TqdmProgress(),
            inpaint_client=inpaint_client,
            weights_dir=weights_dir,
        )
        results.append(
            {"scene": label, "out": str(out), "scene_seconds": scene_seconds, **scene_result(out, manifest)}
        )
    emit(
        "recon",
        results,
        method=method.value,
        preset=preset.value,
        views=args.views or 5,
        split=args.split,
        mean=mean_of([{k: v for k, v in r.items() if k not in ("scene", "out")} for r in results]),
    )
    return 0
