"""Layout depth for the views stereo left mostly bare (issue: every view gets geometry).

A training view whose measured chart depth covers less than `layout.max_measured_share` of
its pixels gets the single-view room structure of `g4splat.layout`: one Manhattan frame for
the scene (every view's segments with its known rotation, the poses stage's up direction and
the vertical global planes' normals), floor and ceiling heights from the horizontal global
planes (else the camera heights), snapping to the vertical global planes. Its depth enters
the plane-aware depth as `DepthSource.LAYOUT` only where nothing measured or plane-fitted is
(FILLED and INVALID pixels), only where its confidence reaches `layout.min_confidence`, and
never on a superpixel whose layout depth disagrees with the measured or plane depth the view
does have there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from g4splat.layout.config import LayoutConfig
from g4splat.layout.manhattan import ManhattanFrame, SegmentView, estimate_manhattan_frame
from g4splat.layout.orientation import Orientation
from g4splat.layout.room_depth import RoomHeights, SnapPlane
from g4splat.layout.segments import Segments
from g4splat.layout.view_layout import ViewLayout, ViewOrientation, view_layout, view_orientation, view_segments
from g4splat.planes.config import PlanesConfig
from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth
from g4splat.planes.room_file import RoomHeightsFile
from g4splat.planes.scene_planes import PlaneView, ScenePlanes
from g4splat.planes.segmentation import colour_regions

HORIZONTAL_COSINE = np.cos(np.radians(10.0))
"""Global planes whose normal is within 10 degrees of up are floors, ceilings or table tops."""
VERTICAL_SINE = np.sin(np.radians(10.0))
"""... and within 10 degrees of horizontal, walls a layout wall may snap to."""
MIN_CHECK_PIXELS = 20
"""A superpixel is checked against the view's measured depth when it has this many such pixels."""


def measured_share(view: PlaneView) -> float:
    """Share of the view's pixels whose depth was measured (valid and not interpolated)."""
    ok = np.isfinite(view.depth) & (view.depth > 0)
    if view.observed is not None:
        ok &= view.observed
    return float(ok.mean())


def views_needing_layout(views: Sequence[PlaneView], config: LayoutConfig) -> list[str]:
    """Names of the views whose measured share is below `config.max_measured_share`."""
    if not config.enabled:
        return []
    return [v.name for v in views if measured_share(v) < config.max_measured_share]


def scene_up(out_dir: Path, views: Sequence[PlaneView]) -> np.ndarray:
    """[3] the poses stage's up direction, else the cameras' mean up (their -y axis)."""
    from g4splat.poses.up_and_scale import SCENE_FRAME_FILE, SceneFrame

    if (Path(out_dir) / SCENE_FRAME_FILE).exists():
        return np.asarray(SceneFrame.load(out_dir).up, dtype=np.float64)
    up = np.sum([-v.camera.R[1] for v in views], axis=0)
    return up / np.linalg.norm(up)


def scene_manhattan_frame(
    views: Sequence[PlaneView], segments: Mapping[str, Segments], up: np.ndarray, planes: ScenePlanes, config: LayoutConfig
) -> ManhattanFrame:
    """The scene's Manhattan frame from every view's segments and the fitted planes' normals."""
    normals = np.array([p.plane.normal for p in planes.planes if p.fitted]).reshape(-1, 3)
    return estimate_manhattan_frame(
        [SegmentView(segments[v.name], v.camera.K, v.camera.R) for v in views],
        up,
        tolerance_deg=config.vp_tolerance_deg,
        theta_step_deg=config.theta_step_deg,
        refine_iterations=config.refine_iterations,
        max_up_change_deg=config.max_up_change_deg,
        plane_normals=normals,
        plane_weight=config.plane_weight,
    )


def room_heights(
    planes: ScenePlanes,
    centres: np.ndarray,
    up: np.ndarray,
    config: LayoutConfig,
    unit_scale: float,
    measured_floor: np.ndarray | None = None,
    measured_ceiling: np.ndarray | None = None,
) -> tuple[RoomHeights, str]:
    """Floor and ceiling heights along `up` and where they came from.

    The floor is the lowest fitted horizontal global plane below every camera with at least
    `min_floor_area_m2`, the ceiling the highest above every camera; without such a plane,
    the lowest level (`lowest_level`) of the measured pixels the layout labels floor whose
    height lies `camera_height_range_m` below the cameras' median height (a handheld capture;
    table tops and seats mostly lie above that band), and the highest of those it labels
    ceiling above every camera; without those, the floor is the
    cameras' median height less `assumed_camera_height_m` (lower confidence).

    Args:
        centres: [V, 3] camera centres of the training views.
        measured_floor, measured_ceiling: [N] heights of measured floor (ceiling) pixels
            (`measured_heights`), or None.
    """
    heights_up = centres @ up
    min_area = config.min_floor_area_m2 * unit_scale**2
    floors, ceilings = [], []
    for plane in planes.planes:
        cosine = float(plane.plane.normal @ up)
        if not plane.fitted or abs(cosine) < HORIZONTAL_COSINE or plane.area < min_area:
            continue
        height = float(plane.plane.centroid @ up)
        if height < heights_up.min():
            floors.append(height)
        elif height > heights_up.max():
            ceilings.append(height)
    ceiling = max(ceilings) if ceilings else None
    if ceiling is None and measured_ceiling is not None:
        above = measured_ceiling[measured_ceiling > heights_up.max()]
        highest = lowest_level(-above, HEIGHT_BIN_M * unit_scale)
        ceiling = None if highest is None else -highest
    if floors:
        return RoomHeights(min(floors), ceiling, 1.0), "global planes"
    if measured_floor is not None:
        low, high = config.camera_height_range_m
        centre = float(np.median(heights_up))
        plausible = (measured_floor >= centre - high * unit_scale) & (measured_floor <= centre - low * unit_scale)
        lowest = lowest_level(measured_floor[plausible], HEIGHT_BIN_M * unit_scale)
        if lowest is not None:
            return RoomHeights(lowest, ceiling, config.measured_floor_confidence), "measured floor pixels"
    assumed = float(np.median(heights_up)) - config.assumed_camera_height_m * unit_scale
    return RoomHeights(assumed, ceiling, config.assumed_floor_confidence), "camera heights"


MIN_HEIGHT_SAMPLES = 200
"""Measured floor (or ceiling) pixels needed for a height from them."""


HEIGHT_BIN_M = 0.03
"""Metres; measured floor heights are histogrammed in bins this wide."""


def lowest_level(heights: np.ndarray, bin_width: float) -> float | None:
    """The lowest well-supported level of `heights` [N]: the median of the samples within one bin
    of the lowest histogram bin holding at least a quarter of the fullest bin's samples (and
    MIN_HEIGHT_SAMPLES / 4). The floor is the lowest horizontal surface, and table tops, seats
    and beds, which a single view labels floor too, lie above it; None with too few samples.
    """
    if len(heights) < MIN_HEIGHT_SAMPLES:
        return None
    edges = np.arange(heights.min(), heights.max() + 2 * bin_width, bin_width)
    counts, edges = np.histogram(heights, bins=edges)
    enough = np.flatnonzero(counts >= max(0.25 * counts.max(), MIN_HEIGHT_SAMPLES / 4))
    centre = 0.5 * (edges[enough[0]] + edges[enough[0] + 1])
    near = heights[np.abs(heights - centre) <= bin_width]
    return float(np.median(near))


def measured_heights(
    views: Sequence[PlaneView],
    orientations: Mapping[str, ViewOrientation],
    depths: Mapping[str, PlaneAwareDepth],
    up: np.ndarray,
    label: Orientation,
) -> np.ndarray:
    """[N] heights along `up` of the pixels labelled `label` (floor or ceiling) whose depth was
    measured or plane-fitted, over every view with an orientation map."""
    heights = []
    for view in views:
        found = orientations.get(view.name)
        if found is None:
            continue
        depth = depths[view.name]
        ok = (found.orientation.labels == label) & np.isin(depth.source, [DepthSource.PLANE, DepthSource.CHART])
        if not ok.any():
            continue
        points = view.camera.unproject_depth(np.where(ok, depth.depth, 0.0).astype(np.float64))[ok]
        heights.append(points @ up)
    return np.concatenate(heights) if heights else np.zeros(0)


def snap_planes(planes: ScenePlanes, up: np.ndarray) -> tuple[SnapPlane, ...]:
    """The fitted vertical global planes as snapping targets."""
    return tuple(
        SnapPlane(p.plane.normal, float(p.plane.offset))
        for p in planes.planes
        if p.fitted and abs(float(p.plane.normal @ up)) < VERTICAL_SINE
    )


def view_regions(view: PlaneView, config: PlanesConfig) -> np.ndarray:
    """[H, W] superpixel ids of a view (every pixel in one): the planes' superpixel segmenter on
    colour alone, at the layout's finer scale."""
    return colour_regions(view.image, config.superpixel, config.layout.superpixel_scale)


def checked_regions(
    layout: np.ndarray, reference: np.ndarray, regions: np.ndarray, max_disagreement: float
) -> tuple[np.ndarray, np.ndarray]:
    """Which superpixels' layout depth the reference depth confirms, and which it refutes.

    Args:
        layout, reference: [H, W] z-depth (NaN where none); regions: [H, W] int ids.
        max_disagreement: a region with at least MIN_CHECK_PIXELS pixels of both is refuted
            when its median |layout / reference - 1| exceeds this, else confirmed.
    Returns:
        (confirmed, refuted): [H, W] bool each; regions with too few pixels are neither.
    """
    both = np.isfinite(layout) & np.isfinite(reference) & (reference > 0)
    ids = regions[both]
    ratio = np.abs(layout[both] / reference[both] - 1.0)
    n = int(regions.max()) + 1
    confirmed, refuted = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    for region in np.unique(ids):
        values = ratio[ids == region]
        if len(values) >= MIN_CHECK_PIXELS:
            off = np.median(values) > max_disagreement
            refuted[region], confirmed[region] = off, not off
    return confirmed[regions], refuted[regions]


def with_layout(
    depth: PlaneAwareDepth, layout: ViewLayout, regions: np.ndarray, config: LayoutConfig
) -> PlaneAwareDepth:
    """`depth` with LAYOUT pixels where it had nothing better (FILLED or INVALID) and the layout
    is confident: `min_confidence` on superpixels the view's measured and plane depth confirm,
    `min_unchecked_confidence` on those it cannot check; never on those it refutes."""
    ld = layout.depth
    better = np.isin(
        depth.source, [DepthSource.PLANE, DepthSource.CHART, DepthSource.INITIAL, DepthSource.NEAR_MEASURED]
    )
    reference = np.where(better, depth.depth, np.nan)
    confirmed, refuted = checked_regions(ld.depth, reference, regions, config.max_disagreement)
    needed = np.where(confirmed, config.min_confidence, config.min_unchecked_confidence)
    take = (
        np.isin(depth.source, [DepthSource.FILLED, DepthSource.INVALID])
        & np.isfinite(ld.depth)
        & (ld.confidence >= needed)
        & ~refuted
    )
    out_depth, normals, source = depth.depth.copy(), depth.normals.copy(), depth.source.copy()
    out_depth[take] = ld.depth[take]
    normals[take] = ld.normals[take]
    source[take] = DepthSource.LAYOUT
    return replace(depth, depth=out_depth, normals=normals, source=source)


def with_published_layout(depth: PlaneAwareDepth, published_depth: np.ndarray, published_normals: np.ndarray, published_source: np.ndarray) -> PlaneAwareDepth:
    """`depth` with the LAYOUT pixels of a view's earlier published maps (same size) put back
    where it has nothing better (FILLED or INVALID): the generative loops recompute the training
    views' plane-aware depth after new views join the planes, and the layout must not be lost."""
    if published_source.shape != depth.source.shape:
        return depth
    take = (published_source == DepthSource.LAYOUT) & np.isin(depth.source, [DepthSource.FILLED, DepthSource.INVALID])
    if not take.any():
        return depth
    out_depth, normals, source = depth.depth.copy(), depth.normals.copy(), depth.source.copy()
    out_depth[take] = published_depth[take]
    normals[take] = published_normals[take]
    source[take] = DepthSource.LAYOUT
    return replace(depth, depth=out_depth, normals=normals, source=source)


@dataclass(frozen=True)
class SceneLayout:
    """The layout of the views that needed one.

    Attributes:
        frame: the scene's Manhattan frame; heights: floor and ceiling; heights_from: where
        the floor came from; views: name -> its layout; regions: name -> [H, W] superpixels;
        reasons: name -> why the view got a layout.
    """

    frame: ManhattanFrame
    heights: RoomHeights
    heights_from: str
    views: dict[str, ViewLayout]
    regions: dict[str, np.ndarray]
    reasons: dict[str, str]


def scene_layout(
    out_dir: Path,
    views: Sequence[PlaneView],
    planes: ScenePlanes,
    depths: Mapping[str, PlaneAwareDepth],
    config: PlanesConfig,
    *,
    unit_scale: float,
    progress=None,
) -> SceneLayout | None:
    """Layouts of the views that need them (None when none does).

    Args:
        depths: every view's plane-aware depth before the layout (`view_plane_depth`): its
            measured and plane pixels place the floor when no global plane does.
    """
    layout_config = config.layout
    needing = views_needing_layout(views, layout_config)
    if not needing:
        return None
    report = progress or (lambda fraction, message: None)
    segments = {v.name: view_segments(v.image, layout_config) for v in views}
    up = scene_up(out_dir, views)
    frame = scene_manhattan_frame(views, segments, up, planes, layout_config)
    by_name = {v.name: v for v in views}
    regions, orientations = {}, {}
    for i, name in enumerate(needing):
        report(0.8 * i / len(needing), f"orientation of {name}")
        view = by_name[name]
        regions[name] = view_regions(view, config)
        orientations[name] = view_orientation(
            image=view.image,
            K=view.camera.K,
            world_to_camera=view.camera.world_to_camera,
            axes=frame.axes,
            regions=regions[name],
            config=layout_config,
            segments=segments[name],
        )
    centres = np.array([v.camera.center for v in views])
    heights, heights_from = room_heights(
        planes,
        centres,
        frame.up,
        layout_config,
        unit_scale,
        measured_floor=measured_heights(views, orientations, depths, frame.up, Orientation.FLOOR),
        measured_ceiling=measured_heights(views, orientations, depths, frame.up, Orientation.CEILING),
    )
    snaps = snap_planes(planes, frame.up)
    layouts, reasons = {}, {}
    for i, name in enumerate(needing):
        report(0.8 + 0.2 * i / len(needing), f"layout depth of {name}")
        view = by_name[name]
        layouts[name] = view_layout(
            image=view.image,
            K=view.camera.K,
            world_to_camera=view.camera.world_to_camera,
            axes=frame.axes,
            regions=regions[name],
            heights=heights,
            config=layout_config,
            unit_scale=unit_scale,
            snap_planes=snaps,
            orientation=orientations[name],
        )
        share = measured_share(view)
        reasons[name] = f"measured depth on {100 * share:.0f} % of its pixels (< {100 * layout_config.max_measured_share:.0f} %)"
    return SceneLayout(frame, heights, heights_from, layouts, regions, reasons)


def room_heights_file(
    out_dir: Path,
    layout: SceneLayout | None,
    views: Sequence[PlaneView],
    planes: ScenePlanes,
    config: PlanesConfig,
    unit_scale: float,
) -> RoomHeightsFile:
    """The room's floor and ceiling: the layout's, or, when no view needed a layout, those the
    global planes give along the poses stage's up direction."""
    if layout is not None:
        heights, source, up = layout.heights, layout.heights_from, layout.frame.up
    else:
        up = scene_up(out_dir, views)
        centres = np.array([v.camera.center for v in views])
        heights, source = room_heights(planes, centres, up, config.layout, unit_scale)
    return RoomHeightsFile(np.asarray(up, dtype=np.float64), heights.floor, heights.ceiling, source, unit_scale)


def layout_note(layout: SceneLayout) -> str:
    """The manifest note: which views got a layout and why."""
    names = ", ".join(f"{Path(n).stem} ({why})" for n, why in layout.reasons.items())
    return (
        f"layout depth (single-view room structure) for {len(layout.reasons)} views: {names}; "
        f"floor from {layout.heights_from}"
    )


def layout_summary(layout: SceneLayout) -> dict:
    """The stage result's record of the layout."""
    return {
        "axes": np.round(layout.frame.axes, 6).tolist(),
        "segment_inlier_share": round(layout.frame.inlier_share, 4),
        "up_change_deg": round(layout.frame.up_change_deg, 3),
        "floor": layout.heights.floor,
        "ceiling": layout.heights.ceiling,
        "floor_from": layout.heights_from,
        "views": {
            name: {
                "reason": layout.reasons[name],
                "segments": len(v.segments),
                "labelled_share": round(float((v.orientation.labels > 0).mean()), 4),
                "layout_depth_share": round(float(np.isfinite(v.depth.depth).mean()), 4),
                "planes": len(v.depth.planes),
                "ceiling": v.depth.ceiling,
            }
            for name, v in layout.views.items()
        },
    }
