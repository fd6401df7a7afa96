"""One view's layout from its image: segments -> axes -> orientation -> ray-cast depth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g4splat.layout.config import LayoutConfig
from g4splat.layout.manhattan import assign_axes, interpretation_normals, vanishing_points
from g4splat.layout.orientation import OrientationMap, orientation_map
from g4splat.layout.room_depth import LayoutDepth, RoomHeights, SnapPlane, layout_depth, world_rays
from g4splat.layout.segments import Segments, detect_segments


@dataclass(frozen=True)
class ViewLayout:
    """Everything the layout found in one view.

    Attributes:
        segments: LSD segments; classes: [N] their frame axis (-1 none).
        vanishing_points: [3, 3] homogeneous, rows x, y, up.
        orientation: the orientation map; depth: the layout depth.
    """

    segments: Segments
    classes: np.ndarray
    vanishing_points: np.ndarray
    orientation: OrientationMap
    depth: LayoutDepth


def view_segments(image: np.ndarray, config: LayoutConfig) -> Segments:
    """LSD segments of an image [H, W, 3], short ones dropped (`min_segment_length`)."""
    h, w = image.shape[:2]
    return detect_segments(image, config.min_segment_length * float(np.hypot(h, w)))


@dataclass(frozen=True)
class ViewOrientation:
    """A view's segments, their axes, its vanishing points and orientation map."""

    segments: Segments
    classes: np.ndarray
    vanishing_points: np.ndarray
    orientation: OrientationMap


def view_orientation(
    *,
    image: np.ndarray,
    K: np.ndarray,
    world_to_camera: np.ndarray,
    axes: np.ndarray,
    regions: np.ndarray,
    config: LayoutConfig,
    segments: Segments | None = None,
) -> ViewOrientation:
    """Segments -> axes -> line sweeping -> superpixel cut (arguments as in `view_layout`)."""
    h, w = regions.shape
    segs = view_segments(image, config) if segments is None else segments
    R = np.asarray(world_to_camera, dtype=np.float64)[:3, :3]
    classes = assign_axes(interpretation_normals(segs, K, R), axes, np.radians(config.vp_tolerance_deg))
    vps = vanishing_points(axes, K, R)
    _, dirs = world_rays(np.asarray(K, np.float64), np.asarray(world_to_camera, np.float64), w, h)
    looks_down = dirs @ axes[2] < 0
    orientation = orientation_map(
        segs,
        classes,
        vps,
        regions,
        looks_down,
        step=config.sweep_step,
        max_length=config.max_sweep * float(np.hypot(h, w)),
        block_width=config.block_width,
        min_labelled=config.min_labelled,
        min_majority=config.min_majority,
        swept_support=config.swept_support,
        gap_width=config.gap_width,
    )
    return ViewOrientation(segs, classes, vps, orientation)


def view_layout(
    *,
    image: np.ndarray,
    K: np.ndarray,
    world_to_camera: np.ndarray,
    axes: np.ndarray,
    regions: np.ndarray,
    heights: RoomHeights,
    config: LayoutConfig,
    unit_scale: float,
    snap_planes: tuple[SnapPlane, ...] = (),
    segments: Segments | None = None,
    orientation: ViewOrientation | None = None,
) -> ViewLayout:
    """The layout of one view.

    Args:
        image: [H, W, 3] uint8 RGB; K: [3, 3]; world_to_camera: [4, 4].
        axes: [3, 3] the scene's Manhattan frame (`ManhattanFrame.axes`).
        regions: [H, W] int superpixel ids (>= 0).
        heights: floor and ceiling heights along axes[2].
        config: the layout config; unit_scale: scene units per metre.
        snap_planes: global planes walls may snap to.
        segments: the view's segments when already detected (`view_segments`).
        orientation: the view's orientation when already computed (`view_orientation`).
    """
    h, w = regions.shape
    found = orientation or view_orientation(
        image=image, K=K, world_to_camera=world_to_camera, axes=axes, regions=regions, config=config, segments=segments
    )
    depth = layout_depth(
        labels=found.orientation.labels,
        support=found.orientation.support,
        regions=regions,
        K=K,
        world_to_camera=world_to_camera,
        axes=axes,
        heights=heights,
        snap_planes=snap_planes,
        min_contacts=max(3, round(config.min_contacts * w)),
        min_contact_share=config.min_contact_share,
        max_relative_spread=config.max_relative_spread,
        snap_distance=config.snap_distance_m * unit_scale,
        snap_angle_deg=config.snap_angle_deg,
        connected_confidence=config.connected_confidence,
        box_tolerance=config.box_tolerance,
        edge_band=config.edge_band,
        detached_confidence=config.detached_confidence,
    )
    return ViewLayout(found.segments, found.classes, found.vanishing_points, found.orientation, depth)
