"""`g4splat bench scenes`: how long generating one procedural benchmark room takes, per kind."""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from pydantic import ValidationError

from g4splat.bench._output import emit
from g4splat.core.errors import UserError
from g4splat.synth.config import RoomKind, SynthConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("scenes", help="time `g4splat scene synth` per room kind")
    parser.add_argument(
        "--kinds",
        default=",".join(k.value for k in RoomKind),
        help="comma-separated room kinds (default: all)",
    )
    parser.add_argument("--seed", type=int, default=1)
    defaults = SynthConfig()
    parser.add_argument("--views", type=int, default=defaults.views)
    parser.add_argument("--width", type=int, default=defaults.width)
    parser.add_argument("--height", type=int, default=defaults.height)
    parser.set_defaults(func=run)


def _kinds(text: str) -> list[RoomKind]:
    names = [k.strip() for k in text.split(",") if k.strip()]
    known = {k.value for k in RoomKind}
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise UserError(f"--kinds takes a comma-separated subset of {sorted(known)}, got {text!r}")
    return [RoomKind(n) for n in names]


def run(args: argparse.Namespace) -> int:
    from g4splat.synth.generator import generate_scene
    from g4splat.synth.writer import write_scene

    kinds = _kinds(args.kinds)
    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, got {args.seed}")
    try:
        config = SynthConfig(views=args.views, width=args.width, height=args.height)
    except ValidationError as err:
        raise UserError(f"invalid scene options: {err.errors()[0]['msg']}") from None
    workers = min(os.cpu_count() or 1, 4)
    results = []
    for kind in kinds:
        with tempfile.TemporaryDirectory(prefix="g4splat-bench-scene-") as tmp:
            start, cpu_start = time.perf_counter(), time.process_time()
            scene = generate_scene(kind, args.seed, config)
            planned = time.perf_counter()
            written = write_scene(Path(tmp) / "scene", scene, workers=workers)
            done, cpu_done = time.perf_counter(), time.process_time()
        results.append(
            {
                "kind": kind.value,
                "seed": args.seed,
                "views": written.views,
                "pieces": written.pieces,
                "triangles": written.triangles,
                "layout_and_path_s": round(planned - start, 3),
                "render_and_write_s": round(done - planned, 3),
                "total_s": round(done - start, 3),
                # CPU seconds of all threads: on a shared machine, wall time says little.
                "cpu_s": round(cpu_done - cpu_start, 3),
                "ms_per_view": round(1000 * (done - planned) / written.views, 1),
                "min_depth_m": round(written.min_depth_m, 3),
            }
        )
    emit(
        "scenes",
        results,
        config={
            "width": config.width,
            "height": config.height,
            "views": config.views,
            "workers": workers,
        },
    )
    return 0
