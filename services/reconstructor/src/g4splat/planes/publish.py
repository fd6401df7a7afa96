"""The planes stage's reading and publishing, shared with the generative loops (which merge
their views into the same planes): the training views as plane modelling sees them, the scene's
unit scale, and `work/planes/` plus its exports."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.scene_io import read_rgb
from PIL import Image

from g4splat.job.layout import SCENE_FRAME_FILE
from g4splat.planes import export
from g4splat.planes.config import PlanesConfig
from g4splat.planes.files import (
    PLANES_DIR,
    ViewPlaneDepth,
    save_view,
)
from g4splat.planes.layout_views import SceneLayout, with_layout
from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth
from g4splat.planes.plane_masks import PlaneMasks
from g4splat.planes.scene_planes import PlaneView, ScenePlanes, view_plane_depth
from g4splat.poses.up_and_scale import SceneFrame
from g4splat.poses.views import PosedViews


def scene_unit_scale(out_dir: Path, scene_dir: Path, views: Sequence[PlaneView], assumed_view_depth: float) -> float:
    """Scene units per metre: the poses stage's estimate (`SceneFrame.units_per_metre`, 1 on
    metric scenes) when the job has one; else 1 when scene.json says metres, else the training
    views' median depth / `assumed_view_depth` (a room seen from inside)."""
    if (Path(out_dir) / SCENE_FRAME_FILE).exists():
        return float(SceneFrame.load(out_dir).units_per_metre)
    metadata = Path(scene_dir) / "scene.json"
    if metadata.exists() and json.loads(metadata.read_text()).get("scale") == "metres":
        return 1.0
    depths = np.concatenate([v.depth[np.isfinite(v.depth) & (v.depth > 0)] for v in views])
    return float(np.median(depths)) / assumed_view_depth if len(depths) else 1.0


def _resized_image(path: Path, width: int, height: int) -> np.ndarray:
    image = read_rgb(path)
    if image.shape[:2] == (height, width):
        return image
    return np.asarray(Image.fromarray(image).resize((width, height), Image.BILINEAR))


def _resized_maps(chart: Any, width: int, height: int) -> tuple[np.ndarray, ...]:
    """A chart's (depth, normals, curvature, visibility, measured) at [height, width]: depth in
    inverse depth over valid pixels, normals bilinearly and renormalised, the others nearest."""
    import torch
    import torch.nn.functional as F

    from g4splat.depth_init.resample import nearest_resample, resample_depth

    depth, _ = resample_depth(torch.from_numpy(chart.depth).float(), torch.ones(chart.depth.shape), width, height)
    normals = torch.from_numpy(np.nan_to_num(chart.normals)).float().permute(2, 0, 1)[None]
    normals = F.interpolate(normals, size=(height, width), mode="bilinear", align_corners=False)[0].permute(1, 2, 0)
    normals = F.normalize(normals, dim=-1).numpy()
    normals[np.linalg.norm(normals, axis=-1) < 0.5] = np.nan
    return (
        depth.numpy(),
        normals.astype(np.float32),
        nearest_resample(chart.curvature, width, height),
        nearest_resample(chart.visibility, width, height),
        nearest_resample(chart.measured, width, height),
    )


def load_plane_views(
    out_dir: Path, resolution: int, *, with_uncharted: bool = False
) -> tuple[list[PlaneView], dict[str, np.ndarray]]:
    """The charted training views at the planes' resolution, and each view's chart curvature.

    Each view's camera is its input camera with the longer side at most `resolution`; images,
    charts and initial depths are resampled to it. `visible_views` is the chart's visibility
    count plus the view itself; `observed` is where the chart's depth was measured, not filled.
    With `with_uncharted`, the training views the charts stage skipped (no initial depth) come
    after them with no depth at all, for the layout to give them some.
    """
    import torch

    from g4splat.charts.chart_set import ChartSet
    from g4splat.depth_init.files import InitialDepths
    from g4splat.depth_init.resample import longer_side_size, resample_depth

    posed = {v.name: v for v in PosedViews.load(out_dir).train}
    charts = ChartSet.load(out_dir)
    initial = InitialDepths.load(out_dir)
    views, curvature = [], {}
    for chart in charts.charts:
        source = posed[chart.name]
        width, height = longer_side_size(source.camera.width, source.camera.height, resolution)
        cam = source.camera.resized(width, height)
        depth, normals, chart_curvature, visibility, measured = _resized_maps(chart, width, height)
        start = torch.from_numpy(initial.by_name(chart.name).aligned.depth)
        initial_depth, _ = resample_depth(start, torch.ones_like(start), width, height)
        known = np.isfinite(depth) & (depth > 0)
        views.append(
            PlaneView(
                name=chart.name,
                camera=cam,
                image=_resized_image(source.image_path, width, height),
                depth=depth,
                normals=normals,
                visible_views=np.where(known, visibility + 1, 0),
                initial_depth=initial_depth.numpy(),
                observed=measured,
            )
        )
        curvature[chart.name] = chart_curvature
    if with_uncharted:
        charted = {c.name for c in charts.charts}
        for source in posed.values():
            if source.name not in charted:
                views.append(uncharted_view(source, resolution))
                curvature[source.name] = np.zeros((views[-1].camera.height, views[-1].camera.width), np.float32)
    return views, curvature


def uncharted_view(source: Any, resolution: int) -> PlaneView:
    """A training view without a chart as the planes see it: image and camera, no depth."""
    from g4splat.depth_init.resample import longer_side_size

    width, height = longer_side_size(source.camera.width, source.camera.height, resolution)
    nothing = np.full((height, width), np.nan, dtype=np.float32)
    return PlaneView(
        name=source.name,
        camera=source.camera.resized(width, height),
        image=_resized_image(source.image_path, width, height),
        depth=nothing,
        normals=np.full((height, width, 3), np.nan, dtype=np.float32),
        visible_views=np.zeros((height, width), dtype=np.int64),
        initial_depth=None,
        observed=np.zeros((height, width), dtype=bool),
    )


def index_entry(view: PlaneView, masks: PlaneMasks, depth: PlaneAwareDepth) -> dict[str, Any]:
    """A view's entry in `planes_index.json`."""
    alignment = depth.alignment
    return {
        "name": view.name,
        "local_planes": masks.count,
        "source_fractions": {s.name.lower(): round(float((depth.source == s).mean()), 4) for s in DepthSource},
        "initial_alignment": None if alignment is None else {"scale": alignment.scale, "shift": alignment.shift},
    }


def publish_plane_depth(
    out_dir: Path,
    views: Sequence[PlaneView],
    masks: Mapping[str, PlaneMasks],
    planes: ScenePlanes,
    config: PlanesConfig,
    curvature: Mapping[str, np.ndarray],
    layout: SceneLayout | None = None,
    base: Mapping[str, PlaneAwareDepth] | None = None,
) -> tuple[dict[str, PlaneAwareDepth], dict[str, ViewPlaneDepth], list[dict[str, Any]]]:
    """Compute and save every view's plane-aware depth (`work/planes/<stem>.*.npy`).

    Args:
        curvature: view name -> [H, W] mean curvature off the planes (0 is written on them).
        layout: the layouts of the views that got one (`scene_layout`), or None.
        base: the views' plane-aware depth before the layout, when already computed.
    Returns:
        (plane-aware depth, the published maps, index entries), per view in order.
    """
    depths, published, entries = {}, {}, []
    for view in views:
        depth = base[view.name] if base is not None else view_plane_depth(view, masks[view.name], planes, config)
        if layout is not None and view.name in layout.views:
            depth = with_layout(depth, layout.views[view.name], layout.regions[view.name], config.layout)
        depths[view.name] = depth
        on_plane = depth.source == DepthSource.PLANE
        view_curvature = np.where(on_plane, 0.0, curvature[view.name]).astype(np.float32)
        labels = masks[view.name].labels
        maps = ViewPlaneDepth(view.name, labels, depth.depth, depth.normals, view_curvature, depth.source)
        save_view(out_dir, maps)
        published[view.name] = maps
        entry = index_entry(view, masks[view.name], depth)
        if layout is not None and view.name in layout.views:
            entry["layout"] = layout.reasons[view.name]
        entries.append(entry)
    return depths, published, entries


def write_exports(
    out_dir: Path,
    views: Sequence[PlaneView],
    masks: Mapping[str, PlaneMasks],
    depths: Mapping[str, PlaneAwareDepth],
    planes: ScenePlanes,
) -> None:
    """Overlays, the coloured plane points (PLY and preview) and `OUT/planes.json`."""
    folder = Path(out_dir) / PLANES_DIR
    export.write_overlays(folder, views, masks, planes)
    cloud = export.plane_points(views, masks, depths, planes)
    export.write_points_ply(folder / "planes_points.ply", cloud.points, cloud.colours)
    export.write_points_preview(folder / "planes_points.png", cloud, [v.camera for v in views])
    export.write_planes_json(out_dir, planes)
