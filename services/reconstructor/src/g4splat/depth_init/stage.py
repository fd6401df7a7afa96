"""Stage `depth_init`: an initial depth per training view, aligned to the sparse points it sees.

Reads the views (`work/poses/views.json`) and the sparse points (`work/points/points3D.ply`);
publishes `work/depth_init/` (see `g4splat.depth_init.files`). The points a view sees are the
points projecting into it that pass a z-buffer test among themselves.
"""

from __future__ import annotations

from typing import Any

from g4splat_shared.scene_io import read_rgb

from g4splat.core.errors import UserError
from g4splat.depth_init.align import align_estimate, depth_range, points_in_view
from g4splat.depth_init.backend import DepthKind, DepthView
from g4splat.depth_init.files import InitialDepth, InitialDepths
from g4splat.depth_init.select import BackendUnavailable, resolve_backend
from g4splat.job.context import JobContext
from g4splat.poses.points_file import read_points
from g4splat.poses.views import PosedViews


class DepthInitStage:
    name = "depth_init"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        config = ctx.config.depth_init
        views = PosedViews.load(ctx.out_dir)
        points = read_points(ctx.out_dir)
        try:
            resolved = resolve_backend(config, device=ctx.config.device)
        except BackendUnavailable as exc:
            raise UserError(str(exc), code="depth_backend_unavailable") from exc
        if resolved.note:
            ctx.note(resolved.note)

        seen = [points_in_view(points.xyz, view.camera, config.alignment) for view in views.train]
        depth_views = [
            DepthView(
                image=read_rgb(view.image_path),
                camera=view.camera,
                depth_range=depth_range(pts, config.mvs.range_percentiles, config.mvs.range_margin),
            )
            for view, pts in zip(views.train, seen)
        ]
        estimates = resolved.backend.estimate_views(depth_views, progress=lambda f, m: ctx.report(0.9 * f, m))
        ctx.report(0.9, "alignment to sparse points")
        initial = []
        for view, estimate, pts in zip(views.train, estimates, seen):
            aligned = align_estimate(estimate, pts, config.alignment)
            if aligned.fit is None:
                kept = "kept unaligned" if estimate.kind is DepthKind.DEPTH else "dropped"
                ctx.note(
                    f"depth of view {view.name} {kept}: fewer than {config.alignment.min_points} of the "
                    f"{len(pts)} sparse points it sees fall on valid depth"
                )
            initial.append(InitialDepth(name=view.name, estimate=estimate, aligned=aligned))
        result = InitialDepths(backend=resolved.backend.name, views=tuple(initial))
        result.save(ctx.out_dir)
        return {
            **result.summary(),
            "points_per_view": {v.name: len(p) for v, p in zip(views.train, seen)},
        }
