"""Stage `charts`: MAtCha chart alignment of the training views' initial depths.

Reads `work/depth_init/` (aligned depths), the views and the sparse points; publishes the
`ChartSet` in `work/charts/` and the loss history in `work/charts/history.json`.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import torch
from g4splat_shared.atomic import atomic_write_json

from g4splat.charts.align_charts import align_charts
from g4splat.charts.chart_set import CHARTS_DIR, Chart, ChartSet
from g4splat.charts.visibility import visibility_counts
from g4splat.core.errors import UserError
from g4splat.depth_init.align import points_in_view
from g4splat.depth_init.files import InitialDepths
from g4splat.depth_init.resample import longer_side_size, resample_depth
from g4splat.geometry.projection import camera_tensors
from g4splat.job.context import JobContext
from g4splat.poses.points_file import read_points
from g4splat.poses.views import PosedViews

HISTORY_FILE = CHARTS_DIR / "history.json"


class ChartsStage:
    name = "charts"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        config = ctx.config.charts
        views = PosedViews.load(ctx.out_dir)
        initial = InitialDepths.load(ctx.out_dir)
        points = read_points(ctx.out_dir)

        cameras, depths, seen, skipped = [], [], [], []
        for view in views.train:
            aligned = initial.by_name(view.name).aligned.depth
            width, height = longer_side_size(view.camera.width, view.camera.height, config.resolution)
            camera = view.camera.resized(width, height)
            depth, _ = resample_depth(torch.from_numpy(aligned), torch.ones(aligned.shape), width, height)
            if not torch.isfinite(depth).any():
                skipped.append(view.name)
                continue
            cameras.append(camera)
            depths.append(depth.numpy())
            pts = points_in_view(points.xyz, camera, ctx.config.depth_init.alignment)
            seen.append((pts.uv, pts.depth))
        if skipped:
            ctx.note(f"no chart for {len(skipped)} views without initial depth (e.g. {skipped[0]})")
        if not cameras:
            raise UserError("no training view has an initial depth to build a chart from", code="no_charts")
        if len({(c.width, c.height) for c in cameras}) != 1:
            raise UserError("chart alignment needs training views of one image size", code="mixed_sizes")

        result = align_charts(
            np.stack(depths),
            cameras,
            seen,
            config,
            seed=ctx.seed,
            device=ctx.config.device,
            progress=lambda f, m: ctx.report(0.95 * f, m),
        )
        ctx.report(0.95, "visibility counts")
        K, w2c = camera_tensors(cameras)
        visibility = visibility_counts(torch.from_numpy(result.depth), K, w2c, config.visibility_tolerance).numpy()
        charts = ChartSet(
            charts=tuple(
                Chart(
                    camera=camera,
                    depth=result.depth[i],
                    normals=result.normals[i],
                    curvature=result.mean_curvature[i],
                    confidence=result.confidence[i],
                    visibility=visibility[i].astype(np.int32),
                    measured=result.measured[i],
                )
                for i, camera in enumerate(cameras)
            )
        )
        charts.save(ctx.out_dir)
        atomic_write_json(ctx.out_dir / HISTORY_FILE, [asdict(h) for h in result.history])
        final = result.history[-1]
        return {
            "charts": len(cameras),
            "resolution": [cameras[0].width, cameras[0].height],
            "iterations": config.iterations,
            "scale": result.scale,
            "final_fit_loss": final.fit,
            "final_alignment_loss": final.alignment,
            "measured_fraction": float(result.measured.mean()),
            "mean_visibility": float(visibility.mean()),
            "mean_abs_change": float(np.mean(np.abs(result.depth - result.initial_depth) / result.initial_depth)),
        }
