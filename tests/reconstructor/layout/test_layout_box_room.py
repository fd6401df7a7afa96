"""The single-view layout on an analytic box room: vanishing points, orientation, depth."""

from __future__ import annotations

import numpy as np
import pytest

from fixtures.lined_box_room import BoxView, render_box, room_axes
from g4splat.layout.config import LayoutConfig
from g4splat.layout.manhattan import SegmentView, estimate_manhattan_frame, vanishing_points
from g4splat.layout.orientation import Orientation
from g4splat.layout.room_depth import RoomHeights, SnapPlane
from g4splat.layout.view_layout import view_layout, view_segments
from g4splat.planes.config import SuperpixelConfig
from g4splat.planes.segmentation import SuperpixelSegmenter

YAW = 23.0
FACE_LABEL = {
    0: Orientation.WALL_X,
    1: Orientation.WALL_X,
    2: Orientation.WALL_Y,
    3: Orientation.WALL_Y,
    4: Orientation.FLOOR,
    5: Orientation.CEILING,
}


def _frame(views: list[BoxView], up: np.ndarray, config: LayoutConfig):
    return estimate_manhattan_frame(
        [SegmentView(view_segments(v.image, config), v.K, v.world_to_camera[:3, :3]) for v in views],
        up,
        tolerance_deg=config.vp_tolerance_deg,
        theta_step_deg=config.theta_step_deg,
        refine_iterations=config.refine_iterations,
        max_up_change_deg=config.max_up_change_deg,
    )


def _regions(view: BoxView) -> np.ndarray:
    masks = SuperpixelSegmenter(SuperpixelConfig()).segment(view.image, np.full(view.image.shape, np.nan))
    return np.argmax(masks, axis=0)


def _layout(view: BoxView, frame, heights: RoomHeights, snap_planes=()):
    return view_layout(
        image=view.image,
        K=view.K,
        world_to_camera=view.world_to_camera,
        axes=frame.axes,
        regions=_regions(view),
        heights=heights,
        config=LayoutConfig(),
        unit_scale=1.0,
        snap_planes=snap_planes,
    )


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.fixture(scope="module")
def box() -> tuple[BoxView, object, object]:
    config = LayoutConfig()
    view = render_box(width=480, height=360, target=(4.0, 3.5, 1.6), yaw_deg=YAW)
    frame = _frame([view], np.array([0.0, 0.0, 1.0]), config)
    return view, frame, _layout(view, frame, RoomHeights(floor=0.0, ceiling=None, confidence=1.0))


def test_vanishing_points_of_a_rendered_manhattan_room_are_within_one_degree():
    config = LayoutConfig()
    views = [
        render_box(width=480, height=360, target=(4.0, 3.5, 1.0), yaw_deg=YAW),
        render_box(width=480, height=360, eye=(3.8, 2.9, 1.4), target=(0.5, 1.0, 0.8), yaw_deg=YAW),
    ]
    tilted_up = np.array([np.sin(np.radians(2.0)), 0.0, np.cos(np.radians(2.0))])
    frame = _frame(views, tilted_up, config)
    truth = room_axes(YAW)
    assert frame.inlier_share > 0.7
    for view in views:
        K, R = view.K, view.world_to_camera[:3, :3]
        found = vanishing_points(frame.axes, K, R)
        expected = vanishing_points(truth, K, R)
        Kinv = np.linalg.inv(K)
        for axis in range(3):
            # Angle between the viewing rays of the two vanishing points.
            assert _angle_deg(Kinv @ found[axis], Kinv @ expected[axis]) < 1.0


def test_frame_from_a_single_view_with_the_true_up_keeps_it():
    config = LayoutConfig()
    view = render_box(width=320, height=240, yaw_deg=YAW)
    frame = _frame([view], np.array([0.0, 0.0, 1.0]), config)
    assert _angle_deg(frame.up, np.array([0.0, 0.0, 1.0])) < 0.5
    assert min(_angle_deg(frame.axes[0], room_axes(YAW)[k]) for k in (0, 1)) < 0.5


def test_box_room_orientation_labels_match_the_faces(box):
    view, _, layout = box
    labels = layout.orientation.labels
    for face, expected in FACE_LABEL.items():
        on_face = view.face == face
        if on_face.mean() < 0.02:
            continue
        known = on_face & (labels != Orientation.UNKNOWN)
        assert known.sum() > 0.7 * on_face.sum(), f"face {face}: {known.sum()} of {on_face.sum()} labelled"
        assert (labels[known] == expected).mean() > 0.9, f"face {face}"


def test_box_room_seen_by_one_camera_gets_floor_ceiling_and_two_walls_within_two_percent(box):
    view, _, layout = box
    depth = layout.depth.depth
    seen_faces = [f for f in FACE_LABEL if (view.face == f).mean() >= 0.02]
    assert {4, 5} <= set(seen_faces) and len(seen_faces) == 4
    for face in seen_faces:
        on_face = view.face == face
        got = on_face & np.isfinite(depth)
        assert got.sum() > 0.6 * on_face.sum(), f"face {face}: depth on {got.sum()} of {on_face.sum()} pixels"
        error = np.abs(depth[got] - view.depth[got]) / view.depth[got]
        assert error.mean() < 0.02, f"face {face}: AbsRel {error.mean():.4f}"
        assert np.percentile(error, 99) < 0.05, f"face {face}"
    assert layout.depth.ceiling == pytest.approx(2.8, rel=0.02)
    assert np.all(layout.depth.confidence[np.isfinite(depth)] > 0)
    assert np.all(layout.depth.confidence[~np.isfinite(depth)] == 0)


def test_box_room_normals_face_the_camera_along_the_frame_axes(box):
    view, frame, layout = box
    R = view.world_to_camera[:3, :3]
    normals = layout.depth.normals
    for face, expected_axis in ((1, 0), (3, 1), (4, 2)):
        got = (view.face == face) & np.isfinite(layout.depth.depth)
        n = normals[got]
        axis = R @ room_axes(YAW)[expected_axis]
        # Pixels at a crease may take the other side's label at the same depth.
        assert (np.abs(n @ axis) > 0.999).mean() > 0.98
    pixel_rays = np.concatenate(
        [np.stack(np.meshgrid(np.arange(view.image.shape[1]), np.arange(view.image.shape[0])), -1), np.ones((*view.face.shape, 1))],
        -1,
    ) @ np.linalg.inv(view.K).T
    ok = np.isfinite(layout.depth.depth)
    assert np.all(np.sum(normals[ok] * pixel_rays[ok], axis=-1) < 0)
    assert np.isnan(normals[~ok]).all()


def test_walls_snap_to_a_matching_global_plane_and_ignore_far_ones():
    config = LayoutConfig()
    view = render_box(width=400, height=300, target=(4.0, 3.5, 1.6), yaw_deg=YAW)
    frame = _frame([view], np.array([0.0, 0.0, 1.0]), config)
    axes = room_axes(YAW)
    # The wall x = 5 (room) as a global plane 4 cm off, and a plane 1 m off that must not snap.
    snap = (SnapPlane(axes[0], 5.04), SnapPlane(-axes[1], -5.0))
    layout = _layout(view, frame, RoomHeights(floor=0.0, ceiling=2.8, confidence=1.0), snap)
    walls = [p for p in layout.depth.planes if p.label is Orientation.WALL_X]
    assert walls and all(p.offset == pytest.approx(5.04) for p in walls if abs(p.offset - 5.0) < 0.2)
    assert any(p.source.value == "snapped" for p in walls)
    on_far_wall = (view.face == 3) & np.isfinite(layout.depth.depth)
    error = np.abs(layout.depth.depth[on_far_wall] - view.depth[on_far_wall]) / view.depth[on_far_wall]
    assert on_far_wall.sum() > 0.5 * (view.face == 3).sum() and (error < 0.02).mean() > 0.95


def test_no_floor_height_gives_no_layout_depth():
    config = LayoutConfig()
    view = render_box(width=200, height=150, yaw_deg=YAW)
    frame = _frame([view], np.array([0.0, 0.0, 1.0]), config)
    layout = _layout(view, frame, RoomHeights(floor=None, ceiling=None, confidence=1.0))
    assert not np.isfinite(layout.depth.depth).any()
    assert (layout.orientation.labels == Orientation.FLOOR).any()
