"""Layout depth in the planes stage: which views get it, the room's heights, the merge."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, look_at

from g4splat.layout.config import LayoutConfig
from g4splat.layout.orientation import Orientation, OrientationMap
from g4splat.layout.room_depth import LayoutDepth
from g4splat.layout.segments import Segments
from g4splat.layout.view_layout import ViewLayout, ViewOrientation
from g4splat.planes.global_planes import GlobalPlanes
from g4splat.planes.layout_views import (
    checked_regions,
    measured_heights,
    measured_share,
    room_heights,
    snap_planes,
    views_needing_layout,
    with_layout,
)
from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth
from g4splat.planes.ransac_fit import Plane
from g4splat.planes.scene_planes import FittedPlane, PlaneView, ScenePlanes

H, W = 30, 40
UP = np.array([0.0, 0.0, 1.0])


def _view(name: str, measured_fraction: float, height: float = 1.5) -> PlaneView:
    K = np.array([[30.0, 0, W / 2], [0, 30.0, H / 2], [0, 0, 1]])
    camera = Camera(K, W, H, look_at(np.array([0.0, 0.0, height]), np.array([3.0, 0.0, 0.5]), UP), name)
    depth = np.full((H, W), 2.0, dtype=np.float32)
    observed = np.zeros((H, W), dtype=bool)
    observed.ravel()[: int(measured_fraction * H * W)] = True
    return PlaneView(
        name=name,
        camera=camera,
        image=np.zeros((H, W, 3), np.uint8),
        depth=depth,
        normals=np.zeros((H, W, 3), np.float32),
        visible_views=np.ones((H, W), np.int64),
        observed=observed,
    )


def _planes(*planes: tuple[np.ndarray, float, float]) -> ScenePlanes:
    fitted = tuple(
        FittedPlane(i, (), Plane(np.asarray(n, float), d, np.asarray(n, float) * d), True, 100, 100, area)
        for i, (n, d, area) in enumerate(planes)
    )
    return ScenePlanes(planes=fitted, membership=GlobalPlanes((), 0), unit_scale=1.0)


def test_views_with_little_measured_depth_need_a_layout():
    views = [_view("a.png", 0.1), _view("b.png", 0.8)]
    assert measured_share(views[0]) == pytest.approx(0.1, abs=0.01)
    assert views_needing_layout(views, LayoutConfig()) == ["a.png"]
    assert views_needing_layout(views, LayoutConfig(max_measured_share=0.9)) == ["a.png", "b.png"]
    assert views_needing_layout(views, LayoutConfig(enabled=False)) == []


def test_floor_comes_from_the_lowest_large_horizontal_plane_below_the_cameras():
    config = LayoutConfig()
    centres = np.array([[0, 0, 1.4], [1, 0, 1.6]])
    planes = _planes(
        (UP, 0.02, 3.0),  # the floor
        (UP, 0.45, 0.6),  # a table top: higher
        (UP, -0.5, 0.1),  # too small to count
        (-UP, -2.7, 2.0),  # the ceiling, normal pointing down
        ([1.0, 0, 0], 3.0, 4.0),  # a wall
    )
    heights, source = room_heights(planes, centres, UP, config, 1.0)
    assert source == "global planes"
    assert heights.floor == pytest.approx(0.02) and heights.ceiling == pytest.approx(2.7)
    assert heights.confidence == 1.0
    assert [s.offset for s in snap_planes(planes, UP)] == [3.0]


def test_floor_without_a_plane_comes_from_measured_floor_pixels_else_camera_heights():
    config = LayoutConfig()
    centres = np.array([[0, 0, 1.4], [1, 0, 1.6]])
    floor_pixels = np.concatenate([np.full(300, 0.05), np.full(50, 1.0)])
    heights, source = room_heights(_planes(), centres, UP, config, 1.0, measured_floor=floor_pixels)
    assert source == "measured floor pixels" and heights.floor == pytest.approx(0.05)
    assert heights.confidence == config.measured_floor_confidence
    heights, source = room_heights(_planes(), centres, UP, config, 2.0, measured_floor=floor_pixels[:100])
    assert source == "camera heights"
    assert heights.floor == pytest.approx(1.5 - 2.0 * config.assumed_camera_height_m)
    assert heights.confidence == config.assumed_floor_confidence and heights.ceiling is None


def test_measured_heights_lift_the_measured_pixels_labelled_floor():
    view = _view("a.png", 1.0)
    labels = np.zeros((H, W), np.uint8)
    labels[20:] = Orientation.FLOOR
    # Depth of the floor z = 0 along each pixel's ray.
    origin, dirs = view.camera.pixel_rays()
    with np.errstate(divide="ignore"):
        floor_depth = (-origin[2] / dirs[..., 2]).astype(np.float32)
    source = np.full((H, W), DepthSource.CHART, np.uint8)
    source[25:] = DepthSource.FILLED
    depth = PlaneAwareDepth(floor_depth, np.zeros((H, W, 3), np.float32), source, None)
    orientation = ViewOrientation(
        Segments(np.zeros((0, 2, 2))), np.zeros(0, int), np.eye(3), OrientationMap(labels, labels, np.ones((H, W)))
    )
    heights = measured_heights([view], {"a.png": orientation}, {"a.png": depth}, UP, Orientation.FLOOR)
    assert len(heights) == 5 * W and np.allclose(heights, 0.0, atol=1e-5)


def _layout(depth: np.ndarray, confidence: np.ndarray) -> ViewLayout:
    labels = np.full((H, W), Orientation.WALL_X, np.uint8)
    normals = np.zeros((H, W, 3), np.float32)
    normals[..., 2] = -1
    orientation = OrientationMap(labels, labels, np.ones((H, W), np.float32))
    ld = LayoutDepth(depth.astype(np.float32), normals, confidence.astype(np.float32), labels, (), None)
    return ViewLayout(Segments(np.zeros((0, 2, 2))), np.zeros(0, int), np.eye(3), orientation, ld)


def test_layout_fills_only_unsupervised_pixels_of_regions_the_view_does_not_refute():
    config = LayoutConfig()
    regions = np.repeat(np.arange(4), W // 4)[None].repeat(H, 0)  # four vertical strips
    truth = np.full((H, W), 2.0, np.float32)
    layout_depth = truth.copy()
    layout_depth[:, 10:20] = 3.0  # strip 1 is wrong
    source = np.full((H, W), DepthSource.FILLED, np.uint8)
    source[:10] = DepthSource.CHART  # the view measured the top third of every strip
    source[:, 30:] = DepthSource.FILLED  # strip 3 has nothing to check against ...
    source[:10, 30:] = DepthSource.FILLED
    depth = PlaneAwareDepth(
        np.where(source == DepthSource.CHART, truth, 5.0), np.zeros((H, W, 3), np.float32), source, None
    )
    confidence = np.full((H, W), 0.4, np.float32)
    confidence[:, 20:30] = 0.1  # strip 2 confirmed but not confident enough
    merged = with_layout(depth, _layout(layout_depth, confidence), regions, config)
    layout = merged.source == DepthSource.LAYOUT
    assert layout[10:, :10].all() and not layout[:10].any()  # strip 0: below its measured part
    assert not layout[:, 10:20].any()  # refuted
    assert not layout[:, 20:30].any()  # not confident
    assert not layout[:, 30:].any()  # unchecked needs min_unchecked_confidence
    assert np.allclose(merged.depth[layout], 2.0) and np.allclose(merged.normals[layout], [0, 0, -1])
    assert (merged.source[:10, :30] == DepthSource.CHART).all() and np.allclose(merged.depth[:10, :30], 2.0)
    confidence[:, 30:] = 0.8
    merged = with_layout(depth, _layout(layout_depth, confidence), regions, config)
    assert (merged.source[:, 30:] == DepthSource.LAYOUT).all()


def test_checked_regions_need_enough_pixels():
    regions = np.zeros((H, W), np.int64)
    regions[:, W // 2 :] = 1
    layout = np.full((H, W), 2.0)
    reference = np.full((H, W), np.nan)
    reference[0, :5] = 2.1  # 5 pixels in region 0: too few
    reference[:, W // 2 :] = 2.5  # region 1: 25 % off
    confirmed, refuted = checked_regions(layout, reference, regions, 0.1)
    assert not confirmed[:, : W // 2].any() and not refuted[:, : W // 2].any()
    assert refuted[:, W // 2 :].all() and not confirmed.any()


def test_the_floor_is_the_lowest_level_not_the_table_tops():
    from g4splat.planes.layout_views import lowest_level

    rng = np.random.default_rng(0)
    heights = np.concatenate([rng.normal(0.0, 0.005, 300), rng.normal(0.72, 0.005, 900), rng.uniform(-0.6, -0.2, 20)])
    assert lowest_level(heights, 0.03) == pytest.approx(0.0, abs=0.01)
    assert lowest_level(heights[:100], 0.03) is None


def test_measured_floor_pixels_outside_the_handheld_band_do_not_place_the_floor():
    config = LayoutConfig()
    centres = np.array([[0, 0, 1.4], [1, 0, 1.6]])
    # Many seat and table pixels at 0.42 m, a few true floor pixels at 0: the band keeps the floor.
    pixels = np.concatenate([np.full(2000, 0.42), np.full(300, 0.0)])
    heights, source = room_heights(_planes(), centres, UP, config, 1.0, measured_floor=pixels)
    assert source == "measured floor pixels" and heights.floor == pytest.approx(0.0)
    # Only table tops: camera heights instead.
    heights, source = room_heights(_planes(), centres, UP, config, 1.0, measured_floor=np.full(2000, 0.42))
    assert source == "camera heights"
