"""`g4splat eval --pred OUT --scene SCENE`: metrics of an output folder, to OUT/metrics.json."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from g4splat_shared.enums import Preset

from g4splat.config import resolve_config
from g4splat.core.errors import UserError
from g4splat.eval.config import EvalConfig, MeshProtocol

METRICS_FILE = "metrics.json"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "eval",
        help="evaluate an output folder against the scene's ground truth",
        description="Mesh, rendering and depth metrics of OUT against SCENE; writes "
        f"OUT/{METRICS_FILE} and prints a table. Metrics without inputs are reported absent.",
    )
    parser.add_argument("--pred", required=True, type=Path, metavar="OUT", help="output folder")
    parser.add_argument("--scene", required=True, type=Path, metavar="SCENE", help="scene folder")
    parser.add_argument(
        "--protocol",
        choices=[p.value for p in MeshProtocol],
        help="mesh protocol(s) (default: the preset's, both)",
    )
    parser.add_argument(
        "--samples", type=int, metavar="N", help="samples per mesh of the samples protocol"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the mesh samples (default 0)")
    parser.add_argument(
        "--preset",
        choices=[p.value for p in Preset],
        default=Preset.PAPER.value,
        help="budget of sample counts (default paper)",
    )
    parser.add_argument(
        "--weights-dir",
        type=Path,
        help="weights folder holding lpips_vgg/ (default $G4SPLAT_WEIGHTS_DIR)",
    )
    parser.set_defaults(func=run)


def eval_config(args: argparse.Namespace) -> EvalConfig:
    """The preset's eval section with the command-line overrides applied."""
    overrides: dict[str, Any] = {}
    if args.protocol is not None:
        overrides["protocol"] = args.protocol
    if args.samples is not None:
        if args.samples <= 0:
            raise UserError(f"--samples must be positive, got {args.samples}")
        overrides["samples"] = args.samples
    from g4splat.core.settings import Settings

    weights = args.weights_dir or Settings().configured_weights_dir()
    if weights is not None:
        overrides["weights_dir"] = str(weights)
    return resolve_config(args.preset, {"eval": overrides}).eval


def run(args: argparse.Namespace) -> int:
    from g4splat_shared.atomic import atomic_write_json
    from g4splat_shared.scene_io import load_scene

    from g4splat.eval.evaluate import evaluate_output
    from g4splat.eval.table import format_table

    pred_dir: Path = args.pred
    if not pred_dir.is_dir():
        raise UserError(f"--pred {pred_dir} is not a folder", "pred_not_found")
    if not args.scene.is_dir():
        raise UserError(f"--scene {args.scene} is not a folder", "scene_not_found")
    config = eval_config(args)
    try:
        scene = load_scene(args.scene)
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot read scene {args.scene}: {exc}", "bad_scene") from exc
    report = evaluate_output(pred_dir, scene, config, seed=args.seed)
    doc = {"pred": str(pred_dir), "scene": str(args.scene), **report.to_json()}
    atomic_write_json(pred_dir / METRICS_FILE, doc)
    print(format_table(doc))
    print(f"wrote {pred_dir / METRICS_FILE}")
    return 0
