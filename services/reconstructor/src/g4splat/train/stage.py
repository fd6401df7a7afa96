"""Stage `train`: initial surfels from the sparse points, fitted to the training views.

When the charts stage ran (`work/charts/`), the chart depths and normals supervise the views
through the MAtCha structure loss; when the planes stage ran too (`work/planes/`), its
plane-aware depths and normals supervise them instead (G4Splat's `pm` rows).

Saves the trained surfels to `work/train/surfels.pt` (atomic) and the loss history to
`work/train/history.json`. While it trains it keeps a snapshot of the whole training state in
`work/train/snapshot.pt` (every `train.snapshot_interval_s`), from which a job whose worker died
goes on instead of starting the stage over. The generative loops train again from these (`work/loop{k}/`);
later stages read the newest surfels through `g4splat.job.layout.current_surfels_path`.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from g4splat_shared.atomic import atomic_write_json

from g4splat.job.context import JobContext
from g4splat.job.layout import TRAIN_CHECKPOINT_FILE, TRAIN_HISTORY_FILE, TRAIN_SNAPSHOT_FILE
from g4splat.train.initial import initial_surfels, training_views


class TrainStage:
    name = "train"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        from g4splat.render.checkpoint import save_checkpoint
        from g4splat.train.resumable import train_resumably

        config = ctx.config.train
        train_views = training_views(ctx)
        model = initial_surfels(ctx, train_views)
        initial = model.num_surfels
        result = train_resumably(
            ctx, model, train_views, config, seed=ctx.seed, snapshot_path=ctx.out_dir / TRAIN_SNAPSHOT_FILE,
            progress=ctx.report,
        )  # fmt: skip
        ctx.check()
        for text in result.notes:
            ctx.note(text)
        metadata = {"iterations": result.iterations, "seed": ctx.seed, "extent": result.extent}
        save_checkpoint(result.model, ctx.out_dir / TRAIN_CHECKPOINT_FILE, metadata=metadata)
        atomic_write_json(
            ctx.out_dir / TRAIN_HISTORY_FILE,
            [{"iteration": h.iteration, "surfels": h.num_surfels, **asdict(h.losses)} for h in result.history],
        )
        return {
            "iterations": result.iterations,
            "initial_surfels": initial,
            "surfels": result.model.num_surfels,
            "final_loss": result.final_losses.total,
            "final_rgb_loss": result.final_losses.rgb,
            "extent": result.extent,
            "backend": result.backend.value,
            "train_resolution": [train_views[0].camera.width, train_views[0].camera.height],
        }

