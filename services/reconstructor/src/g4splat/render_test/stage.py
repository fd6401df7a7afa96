"""Stage `render_test`: colour and depth of the trained surfels at every test view.

Writes `renders/test/<stem>.png` (8-bit RGB at the test camera's full resolution) and
`depth/test/<stem>.npy` (float32 [H, W] camera z-depth in scene units, 0 where nothing is hit).
The depth is the one the mesh is fused from (`config.mesh.depth`, masked by `mesh.min_alpha`):
by default the median depth, where transmittance first drops to 0.5, which stays on one surface
where the expected depth blends foreground and background at edges.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_with
from PIL import Image

from g4splat.job.context import JobContext
from g4splat.job.layout import TEST_DEPTH_DIR, TEST_RENDERS_DIR, current_surfels_path
from g4splat.mesh.extract import depth_view
from g4splat.poses.views import PosedViews
from g4splat.render.surfels import render_surfels


class RenderTestStage:
    name = "render_test"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        from g4splat.render.backend_choice import resolve_raster
        from g4splat.render.checkpoint import load_checkpoint

        views = PosedViews.load(ctx.out_dir)
        if not views.test:
            return {"views": 0}
        train = ctx.config.train
        model, _ = load_checkpoint(current_surfels_path(ctx.out_dir))
        raster, notes = resolve_raster(ctx.config.raster)
        for text in notes:
            ctx.note(text)
        backend = raster.backend.value
        coverage = []
        for i, view in enumerate(views.test):
            ctx.report(i / len(views.test), f"rendering {view.name}")
            render = render_surfels(
                model,
                view.camera,
                backend=backend,
                raster=raster,
                background=train.background,
                device=ctx.config.device,
            )
            rgb = (np.clip(render.rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
            depth = depth_view(render, view.camera, ctx.config.mesh).depth
            png = ctx.out_dir / TEST_RENDERS_DIR / f"{view.stem}.png"
            atomic_write_with(png, lambda tmp, rgb=rgb: Image.fromarray(rgb).save(tmp))
            atomic_write_with(ctx.out_dir / TEST_DEPTH_DIR / f"{view.stem}.npy", lambda tmp, depth=depth: np.save(tmp, depth))
            coverage.append(float((depth > 0).mean()))
        return {"views": len(views.test), "backend": backend, "mean_depth_coverage": float(np.mean(coverage))}
