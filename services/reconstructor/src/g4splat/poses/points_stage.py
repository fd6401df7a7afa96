"""Stage `points`: the initial sparse points, from the scene's points3D or triangulated.

Triangulation uses the training views only (the held-out views must not leak into the
reconstruction); COLMAP's working files stay in `work/points/colmap/`.
"""

from __future__ import annotations

from typing import Any

from g4splat.core.errors import UserError
from g4splat.job.context import JobContext
from g4splat.poses.points_file import write_points
from g4splat.poses.posed_scene import load_posed_scene, posed_scene_dir
from g4splat.poses.triangulate import triangulate_known_poses
from g4splat.poses.views import PosedViews


class SparsePointsStage:
    name = "points"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        config = ctx.config.poses
        views = PosedViews.load(ctx.out_dir)
        scene = load_posed_scene(posed_scene_dir(ctx))
        if scene.points is not None and len(scene.points) > 0:
            points, source, extra = scene.points, "points3D", {}
            ctx.note("initial points from the scene's points3D (made from all its images, not only the training ones)")
        else:
            ctx.report(0.0, f"triangulating {len(views.train)} training views")
            triangulation = config.triangulation
            result = triangulate_known_poses(views.train, ctx.stage_dir(self.name) / "colmap", triangulation, seed=ctx.seed)
            wide = triangulation.wide_baseline
            if len(result.points) < config.min_points and wide.enabled:
                ctx.report(0.5, "too few points: wide-baseline matching")
                retry = triangulation.model_copy(
                    update={
                        "max_num_features": wide.max_num_features,
                        "peak_threshold": wide.peak_threshold,
                        "min_num_inliers": wide.min_num_inliers,
                        "guided_matching": True,
                    }
                )
                second = triangulate_known_poses(views.train, ctx.stage_dir(self.name) / "colmap-wide", retry, seed=ctx.seed)
                ctx.note(
                    f"{len(result.points)} points triangulated, fewer than {config.min_points}: wide-baseline "
                    f"matching ({wide.max_num_features} features, guided) gave {len(second.points)}"
                )
                if len(second.points) > len(result.points):
                    result = second
            points, source, extra = result.points, "triangulated", result.summary()
            per_view = {name: len(ids) for name, ids in result.observations.items()}
            extra["points_per_view"] = {v.name: per_view.get(v.name, 0) for v in views.train}
            bare = [name for name, count in extra["points_per_view"].items() if count == 0]
            if bare:
                ctx.note(f"{len(bare)} training views observe no sparse point: {', '.join(bare)}")
        if len(points) < config.min_points:
            raise UserError(
                f"too few initial points: {len(points)} {source} (need {config.min_points}); the "
                "training views share too little texture or overlap",
                code="too_few_points",
            )
        write_points(ctx.out_dir, points)
        return {"source": source, **extra, "points": len(points)}
