"""Stage `export`: `splats.ply`, `splats_3dgs.ply` and `cameras/` of the trained job."""

from __future__ import annotations

from typing import Any

from g4splat.export.cameras import GeneratedFrame, write_cameras
from g4splat.export.splats import FLAT_SCALE_EPS, splats_from_model, write_2dgs_ply, write_3dgs_ply
from g4splat.generative.files import generated_views
from g4splat.job.context import JobContext
from g4splat.job.layout import CAMERAS_DIR, SPLATS_3DGS_FILE, SPLATS_FILE, current_surfels_path
from g4splat.poses.points_file import read_points
from g4splat.poses.views import PosedViews


class ExportStage:
    name = "export"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        from g4splat.render.checkpoint import load_checkpoint

        model, _ = load_checkpoint(current_surfels_path(ctx.out_dir))
        splats = splats_from_model(model)
        ctx.report(0.0, SPLATS_FILE)
        write_2dgs_ply(ctx.out_dir / SPLATS_FILE, splats)
        ctx.report(0.4, SPLATS_3DGS_FILE)
        write_3dgs_ply(ctx.out_dir / SPLATS_3DGS_FILE, splats)
        ctx.report(0.8, "cameras/")
        views = PosedViews.load(ctx.out_dir)
        generated = [GeneratedFrame(camera, path) for camera, path in generated_views(ctx.out_dir)]
        write_cameras(ctx.out_dir / CAMERAS_DIR, views.train_cameras(), read_points(ctx.out_dir), generated)
        return {
            "surfels": splats.count,
            "cameras": len(views.train),
            "generated_cameras": len(generated),
            "flat_scale_eps": FLAT_SCALE_EPS,
        }
