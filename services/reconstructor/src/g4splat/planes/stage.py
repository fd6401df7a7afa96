"""Stage `planes`: plane masks per view -> global planes -> RANSAC fits -> plane-aware depth.

Reads the training views (`work/poses/views.json`), the aligned charts (chart depth, normals,
mean curvature and cross-view visibility, `work/charts/`) and the initial depth
(`work/depth_init/`); publishes `work/planes/` (see `g4splat.planes.files`), `OUT/planes.json`
and the pictures of `g4splat.planes.export`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from g4splat.job.context import JobContext
from g4splat.planes import export
from g4splat.planes.config import PlanesConfig
from g4splat.planes.files import PLANES_DIR, ViewLayoutMaps, membership_path, save_index, save_layout
from g4splat.planes.layout_views import layout_note, layout_summary, room_heights_file, scene_layout
from g4splat.planes.plane_depth import DepthSource
from g4splat.planes.publish import load_plane_views, publish_plane_depth, scene_unit_scale, write_exports
from g4splat.planes.room_file import save_room
from g4splat.planes.scene_planes import detect_planes, fit_scene_planes, view_plane_depth
from g4splat.planes.segmentation import make_segmenter


class PlanesStage:
    name = "planes"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        config: PlanesConfig = ctx.config.planes
        views, chart_curvature = load_plane_views(ctx.out_dir, config.resolution, with_uncharted=config.layout.enabled)
        unit_scale = scene_unit_scale(ctx.out_dir, ctx.scene_dir, views, config.assumed_view_depth)
        segmenter = make_segmenter(config, ctx.config.device)
        masks = {}
        for i, view in enumerate(views):
            ctx.report(0.3 * i / len(views), f"plane masks of {view.name}")
            masks[view.name] = detect_planes(view, segmenter, config, seed=ctx.seed)
        planes = fit_scene_planes(
            views,
            masks,
            config,
            unit_scale=unit_scale,
            seed=ctx.seed,
            progress=lambda fraction, message: ctx.report(0.3 + 0.5 * fraction, message),
        )
        base = {v.name: view_plane_depth(v, masks[v.name], planes, config) for v in views}
        layout = scene_layout(
            ctx.out_dir,
            views,
            planes,
            base,
            config,
            unit_scale=unit_scale,
            progress=lambda fraction, message: ctx.report(0.8 + 0.1 * fraction, message),
        )
        if layout is not None:
            ctx.note(layout_note(layout))
        room = room_heights_file(ctx.out_dir, layout, views, planes, config, unit_scale)
        save_room(ctx.out_dir, room)
        ctx.report(0.9, "plane-aware depth")
        depths, _, entries = publish_plane_depth(
            ctx.out_dir, views, masks, planes, config, chart_curvature, layout=layout, base=base
        )
        planes.membership.save(membership_path(ctx.out_dir))
        ctx.report(0.95, "exports")
        write_exports(ctx.out_dir, views, masks, depths, planes)
        if layout is not None:
            for name, found in layout.views.items():
                save_layout(
                    ctx.out_dir,
                    ViewLayoutMaps(name, found.depth.depth, found.depth.confidence, found.orientation.labels),
                )
            export.write_layout_pictures(Path(ctx.out_dir) / PLANES_DIR, {v.name: v for v in views}, layout, depths)
        save_index(ctx.out_dir, unit_scale, entries)
        fitted = [p for p in planes.planes if p.fitted]
        return {
            "segmentation": config.segmentation.value,
            "unit_scale": unit_scale,
            "local_planes": sum(m.count for m in masks.values()),
            "global_planes": len(planes.planes),
            "fitted_planes": len(fitted),
            "multi_view_planes": sum(len(p.views) > 1 for p in fitted),
            "plane_pixel_fraction": round(
                float(np.mean([(d.source == DepthSource.PLANE).mean() for d in depths.values()])), 4
            ),
            "layout": None if layout is None else layout_summary(layout),
            "room": {"floor": room.floor, "ceiling": room.ceiling, "floor_from": room.floor_from},
            "views": entries,
        }
