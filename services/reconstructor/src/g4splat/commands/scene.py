"""`g4splat scene synth|sheet`: procedural benchmark rooms and contact sheets of scenes."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from pydantic import ValidationError

from g4splat.core.errors import UserError
from g4splat.synth.config import RoomKind, SynthConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("scene", help="make benchmark scenes and look at scenes")
    actions = parser.add_subparsers(dest="scene_command", required=True, metavar="ACTION")

    synth = actions.add_parser(
        "synth",
        help="generate a furnished procedural room with ground truth (a Replica stand-in)",
    )
    synth.add_argument("--out", required=True, type=Path, help="new (or empty) scene folder")
    synth.add_argument("--seed", type=int, default=0, help="same seed, same scene (default 0)")
    synth.add_argument("--kind", choices=[k.value for k in RoomKind], default=RoomKind.LIVING.value)
    defaults = SynthConfig()
    synth.add_argument("--views", type=int, default=defaults.views, help="views on the path")
    synth.add_argument("--width", type=int, default=defaults.width)
    synth.add_argument("--height", type=int, default=defaults.height)
    synth.add_argument(
        "--split",
        choices=["default", "wide"],
        default="default",
        help="what split.json holds: evenly spaced training views (default) or 'wide', the views of "
        "split-wide.json (different corners, least mutual overlap; always written)",
    )
    synth.set_defaults(func=run_synth)

    sheet = actions.add_parser("sheet", help="write a contact sheet PNG of a scene's views")
    sheet.add_argument("scene", type=Path, help="scene folder")
    sheet.add_argument("--out", type=Path, help="PNG to write (default SCENE/contact_sheet.png)")
    sheet.add_argument("--views", choices=["all", "train", "test"], default="all")
    sheet.set_defaults(func=run_sheet)


def _config(args: argparse.Namespace) -> SynthConfig:
    try:
        return SynthConfig(views=args.views, width=args.width, height=args.height)
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(x) for x in first["loc"]) or "options"
        raise UserError(f"invalid scene options ({where}): {first['msg']}") from None


def run_synth(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from g4splat.synth.generator import generate_scene
    from g4splat.synth.writer import require_empty_folder, write_scene

    try:
        require_empty_folder(args.out)
    except FileExistsError as err:
        raise UserError(str(err), code="out_not_empty") from None
    config = _config(args)
    try:
        scene = generate_scene(RoomKind(args.kind), args.seed, config)
    except (ValueError, RuntimeError) as err:
        raise UserError(str(err), code="no_scene") from None
    workers = min(os.cpu_count() or 1, 4)
    with tqdm(total=config.views, desc="rendering", unit="view", file=sys.stderr) as bar:
        written = write_scene(args.out, scene, on_view=lambda _: bar.update(1), workers=workers)
    if args.split == "wide":
        import shutil

        from g4splat.synth.wide_split import WIDE_SPLIT_FILE

        shutil.copyfile(written.root / WIDE_SPLIT_FILE, written.root / "split.json")
    counts = "/".join(str(n) for n in sorted(scene.splits.train))
    print(
        f"wrote {written.root}: {scene.kind.value} room, seed {scene.seed}, {written.views} views "
        f"{config.width}x{config.height}, {written.pieces} pieces, {written.triangles} triangles, "
        f"train {counts} ({args.split} split.json), test {len(scene.splits.test)}, nearest surface "
        f"{written.min_depth_m:.2f} m, {written.seconds:.1f} s"
    )
    return 0


def run_sheet(args: argparse.Namespace) -> int:
    from g4splat_shared.atomic import atomic_write_with
    from g4splat_shared.scene_io import load_scene

    from g4splat.synth.contact_sheet import ViewSelection, contact_sheet, scene_thumbnails

    try:
        scene = load_scene(args.scene)
        thumbnails = scene_thumbnails(scene, ViewSelection(args.views))
    except ValueError as err:
        raise UserError(str(err), code="bad_scene") from None
    if not thumbnails:
        raise UserError(f"scene {args.scene} has no {args.views} views", code="bad_scene")
    out = args.out or Path(args.scene) / "contact_sheet.png"
    sheet = contact_sheet(thumbnails)
    atomic_write_with(out, lambda tmp: sheet.save(tmp, format="PNG"))
    print(out)
    return 0
