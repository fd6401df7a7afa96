"""Phase 4a of a loop: the generated views with their depth, new ones and earlier loops' ones.

A new view's depth is rendered where the surfels saw it and an estimate aligned to that render
elsewhere (`new_view_depth`); an earlier loop's views are read back as that loop left them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.generative import files
from g4splat.generative.files import InpaintRecord
from g4splat.generative.new_view_depth import completed_depth, estimate_generated_depth
from g4splat.generative.reference_views import ReferenceViews
from g4splat.job.context import JobContext


@dataclass(frozen=True)
class GeneratedView:
    """A generated view ready for depth, planes and training.

    Attributes:
        loop: the loop that made it; camera: its camera (its name is the view's name);
        image: [H, W, 3] uint8 (completed, or after colour consistency); rendered_depth: [H, W]
        float32 (NaN where nothing was hit); seen: [H, W] bool; depth: [H, W] float32
        completed depth (NaN unknown).
    """

    loop: int
    camera: Camera
    image: np.ndarray
    rendered_depth: np.ndarray
    seen: np.ndarray
    depth: np.ndarray


def new_generated_views(
    ctx: JobContext, loop: int, record: InpaintRecord, references: ReferenceViews
) -> list[GeneratedView]:
    """Loop `loop`'s completions (as `record` lists them) with their completed depth."""
    if not record.views:
        return []
    out = ctx.out_dir
    cameras = [v.camera for v in record.views]
    images = [files.read_png(files.view_file(out, loop, c.name, "completed.png"))[..., :3] for c in cameras]
    rendered = [files.load_npy(files.view_file(out, loop, c.name, "depth.npy")) for c in cameras]
    seen = [files.read_mask(files.view_file(out, loop, c.name, "mask.png")) for c in cameras]
    estimates: Sequence[np.ndarray | None]
    if any((mask & np.isfinite(depth)).any() for mask, depth in zip(seen, rendered, strict=True)):
        estimates = estimate_generated_depth(
            images, cameras, rendered, seen, ctx.config.depth_init, device=ctx.config.device,
            reference_images=references.images, reference_cameras=references.cameras, note=ctx.note,
        )  # fmt: skip
    else:
        # Nothing seen to align an estimate to (nor to bound a sweep).
        ctx.note(f"loop {loop}: no generated view has a seen pixel; their depth stays unknown")
        estimates = [None] * len(cameras)
    return [
        GeneratedView(loop, cam, img, dep, mask, completed_depth(dep, mask, est))
        for cam, img, dep, mask, est in zip(cameras, images, rendered, seen, estimates, strict=True)
    ]


def earlier_generated_views(out_dir: Path, loop: int) -> list[GeneratedView]:
    """The views a finished loop `loop` generated, with the images and depth it trained on."""
    record = files.load_inpaint_record(out_dir, loop)
    if record is None:
        return []
    out = []
    for view in record.views:
        name = view.camera.name
        out.append(
            GeneratedView(
                loop=loop,
                camera=view.camera,
                image=files.read_png(files.view_file(out_dir, loop, name, "image.png"))[..., :3],
                rendered_depth=files.load_npy(files.view_file(out_dir, loop, name, "depth.npy")),
                seen=files.read_mask(files.view_file(out_dir, loop, name, "mask.png")),
                depth=files.load_npy(files.view_file(out_dir, loop, name, "completed_depth.npy")),
            )
        )
    return out


def save_generated_views(out_dir: Path, loop: int, views: Sequence[GeneratedView]) -> None:
    """Keep each view's final image and completed depth, as later loops read them back."""
    for view in views:
        files.save_png(files.view_file(out_dir, loop, view.camera.name, "image.png"), view.image)
        files.save_npy(files.view_file(out_dir, loop, view.camera.name, "completed_depth.npy"), view.depth)
