"""Stage `train`: initial surfels from the sparse points, fitted to the training views.

When the charts stage ran (`work/charts/`), the chart depths and normals supervise the views
through the MAtCha structure loss; when the planes stage ran too (`work/planes/`), its
plane-aware depths and normals supervise them instead (G4Splat's `pm` rows).

Saves the trained surfels to `work/train/surfels.pt` (atomic) and the loss history to
`work/train/history.json`.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.scene_io import read_rgb

from g4splat.charts.chart_set import ChartSet
from g4splat.mesh.surfel_render import torch_device
from g4splat.pipeline.context import JobContext
from g4splat.planes.files import planes_published
from g4splat.poses.points_file import read_points
from g4splat.poses.views import PosedViews

CHECKPOINT_FILE = Path("work") / "train" / "surfels.pt"
"""The trained surfels, relative to the job folder; later stages load them from here."""
HISTORY_FILE = Path("work") / "train" / "history.json"


class TrainStage:
    name = "train"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        import torch

        from g4splat.train.checkpoint import save_checkpoint
        from g4splat.train.init_from_points import surfels_from_points
        from g4splat.train.trainer import train_surfels
        from g4splat.train.views import TrainView, resize_view

        config = ctx.config.train
        raster = ctx.config.raster
        views = PosedViews.load(ctx.out_dir)
        points = read_points(ctx.out_dir)
        torch.manual_seed(ctx.seed)
        model = surfels_from_points(
            points.xyz,
            points.rgb,
            cameras=views.train_cameras(),
            sh_degree=config.sh_degree,
            init_opacity=config.init_opacity,
        ).to(torch_device(raster.backend.value, ctx.config.device))
        train_views = []
        for view in views.train:
            image = torch.from_numpy(read_rgb(view.image_path).astype(np.float32) / 255.0)
            full = TrainView(camera=view.camera, image=image, name=view.name)
            train_views.append(resize_view(full, config.downscale))
        if planes_published(ctx.out_dir):
            from g4splat.planes.supervision import with_plane_supervision

            train_views = with_plane_supervision(train_views, ctx.out_dir)
        elif ChartSet.exists(ctx.out_dir):
            from g4splat.charts.supervision import with_chart_supervision

            train_views = with_chart_supervision(train_views, ChartSet.load(ctx.out_dir))
        initial = model.num_surfels
        result = train_surfels(
            model,
            train_views,
            config,
            seed=ctx.seed,
            raster=raster,
            progress=ctx.report,
            should_stop=ctx.is_canceled,
        )
        ctx.check()
        for text in result.notes:
            ctx.note(text)
        metadata = {"iterations": result.iterations, "seed": ctx.seed, "extent": result.extent}
        save_checkpoint(result.model, ctx.out_dir / CHECKPOINT_FILE, metadata=metadata)
        atomic_write_json(
            ctx.out_dir / HISTORY_FILE,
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
