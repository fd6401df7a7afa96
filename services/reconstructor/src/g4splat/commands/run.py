"""`g4splat run --input SCENE --out OUT ...`: reconstruct a scene (a thin CLI around
`g4splat.methods.reconstruct.run_reconstruction`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from g4splat_shared.enums import InpainterBackend, Method, Preset

from g4splat.core.errors import UserError
from g4splat.render import RasterBackend

OUTPUTS = (
    "mesh.ply",
    "mesh.glb",
    "mesh.obj",
    "splats.ply",
    "splats_3dgs.ply",
    "cameras",
    "renders/test",
    "depth/test",
    "renders/mesh_preview.png",
    "metrics.json",
    "manifest.json",
)


def register(subparsers: argparse._SubParsersAction) -> None:
    from g4splat.methods.registry import available_methods, default_method

    methods = ", ".join(m.value for m in available_methods())
    parser = subparsers.add_parser(
        "run",
        help="reconstruct a scene into an output folder",
        description="Reconstruct SCENE into OUT (mesh, surfels, cameras, test renders, metrics). "
        "Rerunning with the same --out resumes: finished stages are skipped.",
    )
    parser.add_argument(
        "--input", required=True, type=Path, metavar="SCENE", help="scene folder, photo folder, zip or video"
    )
    parser.add_argument("--out", required=True, type=Path, metavar="OUT", help="output folder")
    parser.add_argument(
        "--method",
        default=default_method().value,
        help=f"pipeline (available: {methods}; default {default_method().value})",
    )
    parser.add_argument(
        "--preset",
        choices=[p.value for p in Preset],
        help="compute budget (default: paper with a GPU, cpu without)",
    )
    parser.add_argument("--views", type=int, metavar="N", help="number of training views")
    parser.add_argument(
        "--inpainter",
        choices=[b.value for b in InpainterBackend],
        help="generative backend (methods that inpaint)",
    )
    parser.add_argument(
        "--weights-dir",
        type=Path,
        metavar="W",
        help="folder of model weights: <W>/<inpainter>/ for the diffusion inpainters (see `g4splat weights`), "
        "<W>/depth_anything_v2/, <W>/sam/, <W>/lpips_vgg/ (default: $G4SPLAT_WEIGHTS_DIR)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of every random stage (default 0)")
    parser.add_argument(
        "--backend",
        choices=[b.value for b in RasterBackend],
        help="rasterizer backend (default: the preset's)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="override one config field (VALUE parsed as JSON, else taken as text); repeatable",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """`["mesh.resolution=256", "device=cpu"]` -> {"mesh": {"resolution": 256}, "device": "cpu"}."""
    overrides: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise UserError(f"--set expects SECTION.FIELD=VALUE, got {item!r}", code="bad_override")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        *sections, field = key.split(".")
        target = overrides
        for section in sections:
            target = target.setdefault(section, {})
            if not isinstance(target, dict):
                raise UserError(f"--set {key}: {section} is a field, not a section", code="bad_override")
        target[field] = value
    return overrides


def run(args: argparse.Namespace) -> int:
    from g4splat.core.settings import Settings
    from g4splat.inpaint.client import in_process_client
    from g4splat.job.context import SilentProgress
    from g4splat.job.progress_bar import TqdmProgress
    from g4splat.methods.reconstruct import default_device, run_reconstruction

    try:
        method = Method(args.method)
    except ValueError:
        from g4splat.methods.registry import available_methods

        names = ", ".join(m.value for m in available_methods())
        raise UserError(f"unknown method {args.method!r}; available: {names}", code="unknown_method") from None
    if args.preset:
        preset = Preset(args.preset)
    else:
        preset = Preset.PAPER if default_device() == "cuda" else Preset.CPU
    overrides = parse_overrides(args.set)
    if args.backend is not None:
        if args.backend == RasterBackend.GSPLAT.value and default_device() != "cuda":
            raise UserError("--backend gsplat needs a CUDA GPU; use cpu or torch", code="no_gpu")
        overrides.setdefault("raster", {})["backend"] = args.backend
    weights_dir = args.weights_dir or Settings().configured_weights_dir()
    # Built for every method: a single photo needs it in ingest; it loads a backend only when asked.
    inpaint_client = in_process_client(weights_dir, device=overrides.get("device") or default_device())
    manifest = run_reconstruction(
        args.input,
        args.out,
        method=method,
        preset=preset,
        seed=args.seed,
        views=args.views,
        inpainter=InpainterBackend(args.inpainter) if args.inpainter else None,
        progress=SilentProgress() if args.quiet else TqdmProgress(),
        overrides=overrides,
        inpaint_client=inpaint_client,
        weights_dir=weights_dir,
    )
    out: Path = args.out
    seconds = sum(s.seconds or 0.0 for s in manifest.stages)
    if (out / "metrics.json").exists():
        from g4splat.eval.table import format_table

        print(format_table(json.loads((out / "metrics.json").read_text())))
    print(f"g4splat run: {method.value} ({preset.value}) finished in {seconds:.1f} s")
    for name in OUTPUTS:
        if (out / name).exists():
            print(f"  {out / name}")
    for note in manifest.notes:
        print(f"  note: {note}")
    return 0
