"""FILLED chart pixels near measured ones on the same surface supervise; across an edge they do not."""

from __future__ import annotations

import numpy as np
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov

from g4splat.planes.config import PlanesConfig
from g4splat.planes.files import ViewPlaneDepth, save_index, save_view
from g4splat.planes.near_measured import near_measured_mask, with_near_measured
from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth
from g4splat.planes.segmentation import colour_regions
from g4splat.planes.supervision import with_plane_supervision
from g4splat.render.views import TrainView

H, W = 40, 60


def two_surfaces() -> tuple[np.ndarray, np.ndarray]:
    """Regions 0 (left half) and 1 (right half); the left half measured on its 10 left columns,
    the rest FILLED."""
    regions = np.zeros((H, W), np.int64)
    regions[:, W // 2 :] = 1
    source = np.full((H, W), DepthSource.FILLED, np.uint8)
    source[:, :10] = DepthSource.CHART
    return source, regions


def test_filled_pixels_within_the_distance_of_their_regions_measured_ones_count():
    source, regions = two_surfaces()
    near = near_measured_mask(source, regions, max_distance=5.0, min_share=0.2, min_pixels=10)
    np.testing.assert_array_equal(near[:, 10:15], True)
    np.testing.assert_array_equal(near[:, 15:], False)
    assert not near[:, :10].any(), "measured pixels are not relabelled"


def test_a_measured_pixel_across_a_region_edge_does_not_count():
    source, regions = two_surfaces()
    source[:, W // 2 - 3 : W // 2] = DepthSource.PLANE  # measured right at the edge of region 0
    near = near_measured_mask(source, regions, max_distance=5.0, min_share=0.2, min_pixels=10)
    assert near[:, W // 2 - 8 : W // 2 - 3].all()
    assert not near[:, W // 2 :].any(), "region 1 has no measured pixel of its own"


def test_a_mostly_bare_region_keeps_its_filled_pixels():
    source, regions = two_surfaces()
    share = 10 / (W // 2)
    kept = near_measured_mask(source, regions, max_distance=5.0, min_share=share + 0.01, min_pixels=10)
    assert not kept.any()
    taken = near_measured_mask(source, regions, max_distance=5.0, min_share=share - 0.01, min_pixels=10)
    assert taken.any()
    few = near_measured_mask(source, regions, max_distance=5.0, min_share=0.0, min_pixels=10 * H + 1)
    assert not few.any(), "fewer measured pixels than min_pixels"


def test_relabelling_keeps_the_depth_and_normals():
    source, regions = two_surfaces()
    depth = np.linspace(1.0, 2.0, H * W, dtype=np.float32).reshape(H, W)
    normals = np.zeros((H, W, 3), np.float32)
    normals[..., 2] = -1.0
    before = PlaneAwareDepth(depth=depth, normals=normals, source=source, alignment=None)
    after = with_near_measured(before, regions, max_distance=5.0, min_share=0.2, min_pixels=10)
    np.testing.assert_array_equal(after.depth, depth)
    np.testing.assert_array_equal(after.normals, normals)
    assert (after.source == DepthSource.NEAR_MEASURED).sum() == 5 * H
    assert (after.source == DepthSource.FILLED).sum() == (source == DepthSource.FILLED).sum() - 5 * H


def test_near_measured_pixels_supervise_training(tmp_path):
    source, regions = two_surfaces()
    depth = np.full((H, W), 2.0, np.float32)
    normals = np.zeros((H, W, 3), np.float32)
    normals[..., 2] = -1.0
    relabelled = with_near_measured(
        PlaneAwareDepth(depth=depth, normals=normals, source=source, alignment=None),
        regions, max_distance=5.0, min_share=0.2, min_pixels=10,
    )  # fmt: skip
    curvature = np.zeros((H, W), np.float32)
    save_view(tmp_path, ViewPlaneDepth("a.png", np.zeros((H, W), np.int16), depth, normals, curvature, relabelled.source))
    save_index(tmp_path, 1.0, [{"name": "a.png"}])
    cam = Camera(intrinsics_from_fov(W, H, 60.0), W, H, np.eye(4), name="a.png")
    (view,) = with_plane_supervision([TrainView(cam, torch.zeros(H, W, 3), name="a.png")], tmp_path)
    assert torch.isfinite(view.depth[:, :15]).all()
    assert torch.isnan(view.depth[:, 16:]).all(), "FILLED pixels beyond the distance still do not supervise"


def test_colour_regions_split_at_a_colour_edge():
    image = np.zeros((H, W, 3), np.uint8)
    image[:, W // 2 :] = (230, 40, 40)
    regions = colour_regions(image, PlanesConfig().superpixel, 150.0)
    assert regions.shape == (H, W)
    assert len(np.unique(regions[:, : W // 2 - 4])) == 1 and len(np.unique(regions[:, W // 2 + 4 :])) == 1
    assert regions[0, 0] != regions[0, -1]
