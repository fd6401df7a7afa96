"""Phase 5 of a loop: the surfels train on the input views plus every generated view so far.

Generated views weigh `generated_rgb_weight` in the RGB loss and are supervised by their
plane-aware depth where they joined the planes, else by their completed depth. Training
continues from the last surfels (FINETUNE) or restarts from the initial points (RETRAIN); the
result is saved to `work/loop{k}/surfels.pt` with its loss history.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from g4splat_shared.atomic import atomic_write_json

from g4splat.generative.config import GenerativeConfig, LoopTraining
from g4splat.generative.generated_views import GeneratedView
from g4splat.generative.new_view_depth import depth_normals
from g4splat.generative.refine_views import PlaneSupervision
from g4splat.job import layout
from g4splat.job.context import JobContext
from g4splat.job.layout import TRAIN_CHECKPOINT_FILE
from g4splat.render.checkpoint import save_checkpoint
from g4splat.render.surfel_model import SurfelModel
from g4splat.render.surfels import torch_device
from g4splat.render.views import TrainView
from g4splat.train.config import TrainConfig
from g4splat.train.initial import initial_surfels, training_views
from g4splat.train.resumable import train_resumably


def loop_train_config(train: TrainConfig, g: GenerativeConfig) -> TrainConfig:
    """The train section of one loop's training (`loop_iterations` >= 1 iterations).

    A finetune continues after the first training's densification window: it neither densifies
    nor resets opacities, which on surfels fitted by a short first training would prune them
    all (their opacities are below `opacity_cull` right after a reset). A retrain runs the
    whole schedule on the new surfels.
    """
    update: dict[str, Any] = {"iterations": g.loop_iterations}
    if g.loop_training is LoopTraining.FINETUNE:
        update |= {"densify_from": 0, "densify_until": 0}
    return TrainConfig.model_validate({**train.model_dump(), **update})


def surfels_before(out_dir: Path, loop: int) -> Path:
    """The checkpoint loop `loop` starts from: the previous loop's, else the train stage's."""
    for earlier in range(loop - 1, 0, -1):
        path = layout.loop_checkpoint(out_dir, earlier)
        if path.exists():
            return path
    return Path(out_dir) / TRAIN_CHECKPOINT_FILE


def train_loop(
    ctx: JobContext,
    loop: int,
    model: SurfelModel,
    generated: Sequence[GeneratedView],
    supervision: PlaneSupervision,
) -> dict[str, Any]:
    """Train loop `loop`'s surfels and save them; returns the training's summary for the
    loop record. Progress runs from 0.5 to 1."""
    g = ctx.config.generative
    views = [*training_views(ctx), *(generated_train_view(v, supervision, g) for v in generated)]
    if g.loop_training is LoopTraining.RETRAIN:
        model = initial_surfels(ctx, views)
    else:
        model = model.to(torch_device(ctx.config.raster.backend.value, ctx.config.device))
    if g.loop_iterations == 0:
        ctx.note(f"loop {loop}: loop_iterations is 0; the surfels are kept as they were")
        save_checkpoint(model, layout.loop_checkpoint(ctx.out_dir, loop), metadata={"iterations": 0, "loop": loop})
        return {"mode": g.loop_training.value, "iterations": 0, "views": len(views), "surfels": model.num_surfels}
    config = loop_train_config(ctx.config.train, g)
    result = train_resumably(
        ctx, model, views, config, seed=ctx.seed + loop, snapshot_path=layout.loop_snapshot(ctx.out_dir, loop),
        progress=lambda fraction, message: ctx.report(0.5 + 0.5 * fraction, message),
    )  # fmt: skip
    ctx.check()
    for text in result.notes:
        ctx.note(text)
    metadata = {"iterations": result.iterations, "seed": ctx.seed + loop, "extent": result.extent, "loop": loop}
    save_checkpoint(result.model, layout.loop_checkpoint(ctx.out_dir, loop), metadata=metadata)
    atomic_write_json(
        layout.loop_dir(ctx.out_dir, loop) / "history.json",
        [{"iteration": h.iteration, "surfels": h.num_surfels, **asdict(h.losses)} for h in result.history],
    )
    return {
        "mode": g.loop_training.value,
        "iterations": result.iterations,
        "views": len(views),
        "surfels": result.model.num_surfels,
        "final_loss": result.final_losses.total,
        "final_rgb_loss": result.final_losses.rgb,
    }


def generated_train_view(view: GeneratedView, supervision: PlaneSupervision, g: GenerativeConfig) -> TrainView:
    """`view` as a training view: image [H, W, 3] float in [0, 1], depth [H, W], normals
    [H, W, 3] (plane-aware where it has them, else from its completed depth)."""
    name = view.camera.name
    if name in supervision:
        depth, normals = supervision[name]
    else:
        depth, normals = view.depth, depth_normals(view.depth, view.camera)
    return TrainView(
        camera=view.camera,
        image=torch.from_numpy(view.image.astype(np.float32) / 255.0),
        depth=torch.from_numpy(np.asarray(depth, dtype=np.float32)),
        normals=torch.from_numpy(np.asarray(normals, dtype=np.float32)),
        weight=g.generated_rgb_weight,
        name=name,
    )
