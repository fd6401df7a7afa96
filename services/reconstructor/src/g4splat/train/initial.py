"""What the train stage starts from, shared with the generative loops (which train again):
the job's views at training resolution with their structure supervision, and the initial
surfels."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from g4splat_shared.scene_io import read_rgb

from g4splat.charts.chart_set import ChartSet
from g4splat.job.context import JobContext
from g4splat.job.layout import planes_published
from g4splat.poses.points_file import read_points
from g4splat.poses.views import PosedViews
from g4splat.render.surfels import torch_device

if TYPE_CHECKING:
    from g4splat.render.surfel_model import SurfelModel
    from g4splat.render.views import TrainView


def training_views(ctx: JobContext) -> list[TrainView]:
    """The job's input views at training resolution, with their structure supervision: the
    plane-aware depth when the planes stage ran, else the charts' depth, else none."""
    import torch

    from g4splat.render.views import TrainView, resize_view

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
