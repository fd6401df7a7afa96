"""Plane-aware depth handed to training: resampled to the training view, invalid stays NaN."""

from __future__ import annotations

import numpy as np
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov

from g4splat.job.layout import planes_published
from g4splat.planes.files import ViewPlaneDepth, load_plane_depths, save_index, save_view
from g4splat.planes.plane_depth import DepthSource
from g4splat.planes.supervision import with_plane_supervision
from g4splat.render.views import TrainView


def published_view(name: str, h: int = 48, w: int = 64) -> ViewPlaneDepth:
    depth = np.full((h, w), 2.0, np.float32)
    depth[:, : w // 4] = np.nan  # an invalid band
    normals = np.zeros((h, w, 3), np.float32)
    normals[..., 2] = -1.0
    normals[:, : w // 4] = np.nan
    return ViewPlaneDepth(
        name=name,
        labels=np.zeros((h, w), np.int16),
        depth=depth,
        normals=normals,
        curvature=np.zeros((h, w), np.float32),
        source=np.where(np.isnan(depth), 0, 1).astype(np.uint8),
    )


def test_published_views_round_trip_and_reach_training_at_its_resolution(tmp_path):
    assert not planes_published(tmp_path)
    save_view(tmp_path, published_view("a.png"))
    save_index(tmp_path, 1.0, [{"name": "a.png"}])
    assert planes_published(tmp_path)
    loaded = load_plane_depths(tmp_path)["a.png"]
    np.testing.assert_array_equal(loaded.depth, published_view("a.png").depth)

    cam = Camera(intrinsics_from_fov(32, 24, 60.0), 32, 24, np.eye(4), name="a.png")
    other = Camera(cam.K, 32, 24, np.eye(4), name="b.png")
    views = [TrainView(cam, torch.zeros(24, 32, 3), name="a.png"), TrainView(other, torch.zeros(24, 32, 3), name="b.png")]
    a, b = with_plane_supervision(views, tmp_path)
    assert b.depth is None, "a view the planes stage did not see is unchanged"
    assert a.depth.shape == (24, 32) and a.normals.shape == (24, 32, 3)
    assert torch.isnan(a.depth[:, :8]).all() and not torch.any(a.depth == 0)
    torch.testing.assert_close(a.depth[:, 9:], torch.full((24, 23), 2.0))
    torch.testing.assert_close(a.normals[:, 9:], torch.tensor([0.0, 0.0, -1.0]).expand(24, 23, 3))


def test_filled_chart_pixels_do_not_supervise(tmp_path):
    view = published_view("a.png")
    source = view.source.copy()
    source[:24, 16:] = DepthSource.FILLED  # the top half's chart depth was interpolated
    save_view(tmp_path, ViewPlaneDepth(view.name, view.labels, view.depth, view.normals, view.curvature, source))
    save_index(tmp_path, 1.0, [{"name": "a.png"}])
    cam = Camera(intrinsics_from_fov(64, 48, 60.0), 64, 48, np.eye(4), name="a.png")
    (a,) = with_plane_supervision([TrainView(cam, torch.zeros(48, 64, 3), name="a.png")], tmp_path)
    assert torch.isnan(a.depth[:24, 16:]).all() and (a.normals[:24, 16:] == 0).all()
    torch.testing.assert_close(a.depth[24:, 16:], torch.full((24, 48), 2.0))
    assert torch.isfinite(a.normals[24:, 16:]).all() and (a.normals[24:, 16:, 2] == -1).all()
