"""Plane-sweep stereo on the analytic box room: accuracy, geometric consistency, source choice."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from fixtures import box_room
from g4splat.depth_init.backend import DepthKind, DepthView
from g4splat.depth_init.config import MvsConfig
from g4splat.depth_init.mvs import (
    MvsBackend,
    consistent_source_counts,
    grayscale,
    inverse_depth_planes,
    plane_sweep,
    select_sources,
)
from g4splat.depth_init.resample import resample_depth
from g4splat.geometry.projection import camera_tensors

WIDTH, HEIGHT = 160, 120


@pytest.fixture(scope="module")
def room():
    cams = box_room.cameras(5, WIDTH, HEIGHT)
    renders = [box_room.render(c) for c in cams]
    images = [(rgb * 255 + 0.5).astype(np.uint8) for rgb, _ in renders]
    return cams, images, [d for _, d in renders]


def _relative_error(depth: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.abs(depth - truth) / truth


def test_plane_sweep_recovers_depth_on_confident_pixels(room):
    cams, images, truths = room
    config = MvsConfig(num_planes=48)
    K, w2c = camera_tensors(cams, torch.float64)
    grays = [grayscale(im) for im in images]
    near, far = 0.7 * truths[2].min(), 1.3 * truths[2].max()
    result = plane_sweep(
        grays[2], K[2], w2c[2], torch.stack([grays[1], grays[3]]), K[[1, 3]], w2c[[1, 3]],
        inverse_depth_planes(near, far, config.num_planes), config,
    )  # fmt: skip
    depth, confidence = result.depth.numpy(), result.confidence.numpy()
    assert depth.shape == (HEIGHT, WIDTH)
    assert np.array_equal(np.isfinite(depth), confidence > 0)
    confident = confidence > 0.3
    assert confident.mean() > 0.5
    error = _relative_error(depth[confident], truths[2][confident])
    assert np.median(error) < 0.01
    assert np.percentile(error, 95) < 0.05
    assert ((confidence >= 0) & (confidence <= 1)).all()


def test_consistency_check_removes_an_injected_wrong_patch(room):
    cams, _, truths = room
    config = MvsConfig()
    K, w2c = camera_tensors(cams[1:3], torch.float64)
    reference = torch.from_numpy(truths[1].copy())
    reference[40:70, 60:100] *= 1.25
    source = torch.from_numpy(truths[2].copy())
    counts = consistent_source_counts([reference, source], K, w2c, [[1], [0]], config)
    patch = np.zeros((HEIGHT, WIDTH), dtype=bool)
    patch[40:70, 60:100] = True
    # The patch lies where view 2 sees view 1's surface: its correct depths would agree.
    clean = consistent_source_counts([torch.from_numpy(truths[1]), source], K, w2c, [[1], [0]], config)
    assert clean[0].numpy()[patch].mean() > 0.95
    assert counts[0].numpy()[patch].sum() == 0
    overlap = clean[0].numpy() > 0
    assert overlap.mean() > 0.4
    np.testing.assert_array_equal(counts[0].numpy()[~patch], clean[0].numpy()[~patch])


def test_backend_gives_full_size_metric_depth_and_no_depth_where_textureless(room):
    cams, images, truths = room
    config = MvsConfig(resolution=96, num_planes=32)
    flat = images[2].copy()
    flat[20:60, 30:90] = 128
    views = [
        DepthView(image=im, camera=cam, depth_range=(0.7 * d.min(), 1.3 * d.max()))
        for im, cam, d in zip([images[1], flat, images[3]], cams[1:4], truths[1:4])
    ]
    estimates = MvsBackend(config).estimate_views(views)
    assert len(estimates) == 3
    for estimate, truth in zip(estimates, truths[1:4]):
        assert estimate.kind is DepthKind.DEPTH and estimate.shape == (HEIGHT, WIDTH)
        valid = estimate.valid
        assert valid.mean() > 0.2
        assert np.median(_relative_error(estimate.values[valid], truth[valid])) < 0.02
    assert not estimates[1].valid[25:55, 35:85].any(), "no depth is made up on a textureless patch"


def _camera_at(eye, target) -> Camera:
    K = intrinsics_from_fov(64, 48, 60.0)
    return Camera(K, 64, 48, look_at(np.array(eye, float), np.array(target, float), np.array([0.0, 0.0, 1.0])))


def test_select_sources_prefers_near_views_and_skips_unusable_ones():
    cams = [
        _camera_at([0, 0, 0], [0, 5, 0]),  # reference
        _camera_at([0.5, 0, 0], [0.5, 5, 0]),  # near, parallel
        _camera_at([1.5, 0, 0], [1.5, 5, 0]),  # farther
        _camera_at([0.001, 0, 0], [0.001, 5, 0]),  # baseline too short
        _camera_at([0.3, 0, 0], [5.3, 0, 0]),  # looks 90 degrees away
    ]
    config = MvsConfig(num_sources=3)
    assert select_sources(cams, 0, scene_depth=4.0, config=config) == [1, 2]
    assert select_sources(cams, 0, scene_depth=4.0, config=MvsConfig(num_sources=1)) == [1]


def test_planes_are_uniform_in_inverse_depth():
    planes = inverse_depth_planes(1.0, 4.0, 5).numpy()
    assert planes[0] == pytest.approx(1.0) and planes[-1] == pytest.approx(4.0)
    np.testing.assert_allclose(np.diff(1.0 / planes), -0.1875)
    with pytest.raises(ValueError):
        inverse_depth_planes(2.0, 1.0, 4)


def test_resample_depth_keeps_constant_depth_and_does_not_fill_holes():
    depth = torch.full((8, 10), 2.0)
    depth[3, 4] = float("nan")
    up, conf = resample_depth(depth, torch.ones(8, 10), 20, 16)
    finite = torch.isfinite(up)
    assert torch.allclose(up[finite], torch.tensor(2.0))
    # One input hole blocks at most the output pixels that blend it (a 4 x 4 block around it).
    assert (~finite).sum() <= 16 and not finite[7, 9]
    assert (conf[~finite] == 0).all() and (conf[finite] > 0.99).all()
    down, _ = resample_depth(depth, torch.ones(8, 10), 5, 4)
    assert torch.isfinite(down).all() and torch.allclose(down, torch.tensor(2.0))
