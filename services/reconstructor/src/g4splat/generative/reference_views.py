"""Phase 1 of a loop: every training photo with the best depth map it has.

Plane-aware depth when the planes stage ran for the view, else its chart's, else the current
surfels' rendered median depth (the planes and charts stages may skip a view).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import read_rgb

from g4splat.charts.chart_set import ChartSet
from g4splat.generative.rendering import nan_where_empty, render_view, resized
from g4splat.job.context import JobContext
from g4splat.job.layout import planes_published
from g4splat.planes.files import load_plane_depths
from g4splat.poses.views import PosedViews, downscaled
from g4splat.render.surfel_model import SurfelModel


class DepthSourceKind(str, Enum):
    """Where the training views' depth for the visibility grid came from."""

    PLANES = "plane-aware"
    CHARTS = "chart"
    RENDERED = "rendered median"


@dataclass(frozen=True)
class ReferenceViews:
    """The training photos with a depth map each, at the depth maps' size.

    Attributes:
        images: per view [H, W, 3] uint8; depths: [H, W] float32 z-depth, NaN = unknown;
        cameras: at [H, W]; sources: where each depth came from.
    """

    images: tuple[np.ndarray, ...]
    depths: tuple[np.ndarray, ...]
    cameras: tuple[Camera, ...]
    sources: tuple[DepthSourceKind, ...]

    def source_counts(self) -> dict[str, int]:
        """How many views took their depth from each source."""
        return {kind.value: self.sources.count(kind) for kind in DepthSourceKind if kind in self.sources}


def reference_views(ctx: JobContext, model: SurfelModel) -> ReferenceViews:
    """Each training view of the job with its best depth (see the module docstring)."""
    planes = load_plane_depths(ctx.out_dir) if planes_published(ctx.out_dir) else {}
    charts = {c.name: c for c in ChartSet.load(ctx.out_dir).charts} if ChartSet.exists(ctx.out_dir) else {}
    images: list[np.ndarray] = []
    depths: list[np.ndarray] = []
    cameras: list[Camera] = []
    sources: list[DepthSourceKind] = []
    for view in PosedViews.load(ctx.out_dir).train:
        if view.name in planes:
            depth = planes[view.name].depth
            camera = view.camera.resized(depth.shape[1], depth.shape[0])
            sources.append(DepthSourceKind.PLANES)
        elif view.name in charts:
            depth, camera = charts[view.name].depth, charts[view.name].camera
            sources.append(DepthSourceKind.CHARTS)
        else:
            camera = downscaled(view.camera, ctx.config.train.downscale)
            depth = render_view(ctx, model, camera).depth_median
            sources.append(DepthSourceKind.RENDERED)
        cameras.append(camera)
        depths.append(nan_where_empty(depth))
        images.append(resized(read_rgb(view.image_path), camera.width, camera.height))
    return ReferenceViews(tuple(images), tuple(depths), tuple(cameras), tuple(sources))
