"""Stage `train`: initial surfels from the sparse points, fitted to the training views.

When the charts stage ran (`work/charts/`), the chart depths and normals supervise the views
through the MAtCha structure loss; when the planes stage ran too (`work/planes/`), its
plane-aware depths and normals supervise them instead (G4Splat's `pm` rows).

Saves the trained surfels to `work/train/surfels.pt` (atomic) and the loss history to
`work/train/history.json`. The generative loops train again from these (`work/loop{k}/`);
later stages read the newest surfels through `current_surfels_path`.
"""

from __future__ import annotations

from dataclasses import asdict
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.scene_io import read_rgb

from g4splat.charts.chart_set import ChartSet
from g4splat.generative.files import finished_loops, loop_checkpoint
from g4splat.mesh.surfel_render import torch_device
from g4splat.pipeline.context import JobContext
from g4splat.planes.files import planes_published
from g4splat.poses.points_file import read_points
from g4splat.poses.views import PosedViews

if TYPE_CHECKING:
    from g4splat.train.surfel_model import SurfelModel
    from g4splat.train.views import TrainView

CHECKPOINT_FILE = Path("work") / "train" / "surfels.pt"
"""The trained surfels, relative to the job folder; later stages load them from here."""
HISTORY_FILE = Path("work") / "train" / "history.json"


def current_surfels_path(out_dir: Path) -> Path:
    """The newest surfels of a job: the last finished generative loop's, else the train stage's."""
    loops = finished_loops(out_dir)
    return loop_checkpoint(out_dir, loops[-1]) if loops else Path(out_dir) / CHECKPOINT_FILE


def training_views(ctx: JobContext) -> list[TrainView]:
    """The job's input views at training resolution, with their structure supervision: the
    plane-aware depth when the planes stage ran, else the charts' depth, else none."""
    import torch

    from g4splat.train.views import TrainView, resize_view

    downscale = ctx.config.train.downscale
    views = []
    for view in PosedViews.load(ctx.out_dir).train:
        image = torch.from_numpy(read_rgb(view.image_path).astype(np.float32) / 255.0)
        views.append(resize_view(TrainView(camera=view.camera, image=image, name=view.name), downscale))
    if planes_published(ctx.out_dir):
        from g4splat.planes.supervision import with_plane_supervision

        return with_plane_supervision(views, ctx.out_dir)
    if ChartSet.exists(ctx.out_dir):
        from g4splat.charts.supervision import with_chart_supervision

        return with_chart_supervision(views, ChartSet.load(ctx.out_dir))
    return views


def initial_surfels(ctx: JobContext, views: Sequence[TrainView] = ()) -> SurfelModel:
    """Surfels from the sparse points and, when `views` carry supervision depth, from up to
    `dense_init_points` pixels of it plus `bare_view_init_points` of the views the sparse
    points miss; on the training device, seeded by the job's seed."""
    import torch

    from g4splat.train.dense_init import supervision_points, views_without_points
    from g4splat.train.init_from_points import estimate_normals, surfels_from_points

    config = ctx.config.train
    points = read_points(ctx.out_dir)
    cameras = PosedViews.load(ctx.out_dir).train_cameras()
    torch.manual_seed(ctx.seed)
    seeds = supervision_points(views, config.dense_init_points, seed=ctx.seed)
    bare = views_without_points(views, points.xyz, config.bare_view_min_points) if config.bare_view_init_points else []
    if bare:
        bare_seeds = supervision_points(bare, config.bare_view_init_points, seed=ctx.seed + 1)
        if len(bare_seeds):
            ctx.note(
                f"{len(bare_seeds)} surfels seeded from the supervision depth of {len(bare)} views with fewer "
                f"than {config.bare_view_min_points} sparse points ({', '.join(v.name for v in bare)})"
            )
            seeds = seeds + bare_seeds
    xyz, rgb = points.xyz, points.rgb.astype(np.float64) / 255.0
    normals = None
    if len(seeds):
        # The sparse points' normals come from their neighbourhoods in the dense cloud.
        everything = np.concatenate([xyz, seeds.xyz])
        sparse_normals = estimate_normals(everything, cameras=cameras)[: len(xyz)]
        xyz, rgb = everything, np.concatenate([rgb, seeds.rgb])
        normals = np.concatenate([sparse_normals, seeds.normals])
    model = surfels_from_points(
        xyz,
        rgb,
        normals,
        cameras=cameras,
        sh_degree=config.sh_degree,
        init_opacity=config.init_opacity,
    )
    return model.to(torch_device(ctx.config.raster.backend.value, ctx.config.device))


class TrainStage:
    name = "train"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        from g4splat.train.checkpoint import save_checkpoint
        from g4splat.train.trainer import train_surfels

        config = ctx.config.train
        raster = ctx.config.raster
        train_views = training_views(ctx)
        model = initial_surfels(ctx, train_views)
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
