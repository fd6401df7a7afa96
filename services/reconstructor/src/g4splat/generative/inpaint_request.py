"""Phase 3 of a loop: select views among the candidates, complete them in one inpaint request,
and keep the request id and the completions under `work/loop{k}/` before anything else happens,
so that a resumed job never asks twice.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import replace

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.inpaint_protocol import InpaintParameters
from g4splat_shared.scene_io import read_rgb

from g4splat.generative import files
from g4splat.generative.candidate_views import RenderedCandidate, render_candidates
from g4splat.generative.candidates import CameraOrigin, candidate_cameras
from g4splat.generative.files import InpaintRecord, SelectedView
from g4splat.generative.reference_views import ReferenceViews
from g4splat.generative.rendering import resized, to_uint8
from g4splat.generative.view_selection import Candidate, invisible_fraction, select_views
from g4splat.job.context import JobContext
from g4splat.job.inpaint import InpaintOutput, InpaintTarget, InpaintView
from g4splat.poses.views import PosedViews, downscaled
from g4splat.render.surfel_model import SurfelModel


def inpaint_loop(ctx: JobContext, loop: int, model: SurfelModel, references: ReferenceViews) -> InpaintRecord:
    """Loop `loop`'s generated views: candidates, masks, selection, one inpaint request.

    Saves each selected view's render, mask, rendered depth and completion, then the
    `InpaintRecord` (which marks the phase as done); progress runs from 0.05 to 0.3.
    """
    seconds: dict[str, float] = {}
    candidates = candidate_cameras(ctx, loop, references)
    seconds["grid"] = candidates.grid_seconds

    clock = time.perf_counter()
    rendered: list[RenderedCandidate] = []

    def rendered_on_demand() -> Iterator[Candidate]:
        for view in render_candidates(ctx, model, candidates):
            rendered.append(view)
            yield view.candidate

    picked = select_views(rendered_on_demand(), ctx.config.generative, seed=ctx.seed + loop)
    seconds["render_and_select"] = time.perf_counter() - clock

    selected: list[tuple[Camera, CameraOrigin, RenderedCandidate]] = []
    for index, at in enumerate(picked):
        camera, origin = candidates.cameras[at]
        selected.append((replace(camera, name=files.generated_name(loop, index)), origin, rendered[at]))
    clock = time.perf_counter()
    request_id = ""
    completed: list[np.ndarray] = []
    if selected:
        ctx.report(0.3, f"inpainting {len(selected)} views ({ctx.inpainter.value})")
        targets = [(c, to_uint8(r.render.rgb), r.candidate.seen) for c, _, r in selected]
        output = ask_inpainter(ctx, loop, targets)
        request_id, completed = output.request_id, list(output.images)
        seconds["inpainter_load"] = output.timings.load_s
        seconds["inpainter_inpaint"] = output.timings.inpaint_s
    else:
        ctx.note(f"loop {loop}: no candidate view passed the selection; nothing inpainted")
    seconds["inpaint"] = time.perf_counter() - clock

    # Not strict: the views kept are those the inpainter answered, as before the split.
    views = [
        _save_completion(ctx, loop, camera, origin, view, image)
        for (camera, origin, view), image in zip(selected, completed, strict=False)
    ]
    record = InpaintRecord(
        loop=loop,
        backend=ctx.inpainter.value,
        request_id=request_id,
        candidates=candidates.origin_counts(),
        views=tuple(views),
        seconds=seconds,
    )
    files.save_inpaint_record(ctx.out_dir, record)
    return record


def ask_inpainter(
    ctx: JobContext, loop: int, targets: Sequence[tuple[Camera, np.ndarray, np.ndarray]]
) -> InpaintOutput:
    """One request for all `targets` (camera, render [H, W, 3] uint8, seen [H, W] bool), the
    training photos (at training resolution) as references."""
    if ctx.inpaint_client is None:
        raise RuntimeError(
            f"stage loop{loop} inpaints, but the job has no inpaint client: the caller that builds the "
            "JobContext passes one (g4splat.inpaint.client.in_process_client for this process)"
        )
    downscale = ctx.config.train.downscale
    references = []
    for view in PosedViews.load(ctx.out_dir).train:
        camera = downscaled(view.camera, downscale)
        references.append(InpaintView(resized(read_rgb(view.image_path), camera.width, camera.height), camera))
    return ctx.inpaint_client.inpaint(
        ctx.inpainter,
        ctx.seed + loop,
        [InpaintTarget(image=image, seen=seen, camera=camera) for camera, image, seen in targets],
        references,
        InpaintParameters(num_inference_steps=ctx.config.generative.inpaint_steps),
    )


def _save_completion(
    ctx: JobContext, loop: int, camera: Camera, origin: CameraOrigin, view: RenderedCandidate, image: np.ndarray
) -> SelectedView:
    """Keep a selected view's render, mask, rendered depth and completion ([H, W, 3] uint8)."""
    name, candidate = camera.name, view.candidate
    rgb = to_uint8(view.render.rgb)
    files.save_png(files.view_file(ctx.out_dir, loop, name, "render.png"), rgb)
    files.save_png(files.view_file(ctx.out_dir, loop, name, "mask.png"), candidate.seen)
    files.save_npy(files.view_file(ctx.out_dir, loop, name, "depth.npy"), candidate.depth)
    # Backends that generate whole views from the cameras (SEVA) return the seen pixels
    # repainted too: the render is kept there, as every backend's contract says.
    kept = np.where(candidate.seen[..., None], rgb, np.asarray(image, dtype=np.uint8))
    files.save_png(files.view_file(ctx.out_dir, loop, name, "completed.png"), kept)
    return SelectedView(camera, origin, invisible_fraction(candidate))
