"""Depth of generated views: disparity alignment, completion, normals, and the estimate itself."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from fixtures import box_room
from g4splat.depth_init.backend import DepthEstimate, DepthKind
from g4splat.depth_init.config import DepthBackendKind, DepthInitConfig
from g4splat.depth_init.select import ResolvedBackend
from g4splat.generative.new_view_depth import (
    align_disparity,
    completed_depth,
    depth_normals,
    estimate_generated_depth,
)

W, H = 96, 72


def ramp_depth(h: int = 40, w: int = 50) -> np.ndarray:
    u = np.linspace(0.0, 1.0, w)[None]
    v = np.linspace(0.0, 1.0, h)[:, None]
    return (1.5 + 1.0 * u + 0.5 * v).astype(np.float64)


def test_align_disparity_recovers_an_affine_disparity_map():
    target = ramp_depth()
    source = 1.0 / ((1.0 / target - 0.1) / 2.5)  # true disparity = 2.5 x source disparity + 0.1
    mask = np.zeros(target.shape, bool)
    mask[:, :20] = True
    aligned = align_disparity(source, target, mask)
    assert aligned is not None
    assert np.allclose(aligned, target, rtol=1e-5), "the fit on one part extends to the rest"


def test_align_disparity_ignores_a_few_wrong_matches():
    target = ramp_depth()
    source = 1.0 / ((1.0 / target - 0.1) / 2.5)
    wrong = np.random.default_rng(0).random(target.shape) < 0.05
    source[wrong] *= 3.0
    aligned = align_disparity(source, target, np.ones(target.shape, bool))
    assert np.allclose(aligned[~wrong], target[~wrong], rtol=1e-4)
    plain = align_disparity(source, target, np.ones(target.shape, bool), refit_rounds=0)
    assert np.abs(plain[~wrong] - target[~wrong]).max() > 1e-2, "without the refit they bias the fit"


def test_align_disparity_rejects_few_pixels_and_negative_scales():
    target = ramp_depth()
    mask = np.zeros(target.shape, bool)
    mask[:5, :10] = True
    assert align_disparity(target * 2.0, target, mask) is None, "50 pixels are too few"
    everywhere = np.ones(target.shape, bool)
    inverted = 1.0 / (5.0 - 1.0 / target)  # disparity decreasing where the truth's increases
    assert align_disparity(inverted, target, everywhere) is None


def test_align_disparity_of_a_constant_source_fits_the_scale():
    target = np.full((20, 20), 2.0)
    aligned = align_disparity(np.full((20, 20), 4.0), target, np.ones((20, 20), bool))
    assert aligned is not None and np.allclose(aligned, 2.0)


def test_align_disparity_marks_non_positive_disparity_nan():
    target = ramp_depth()
    source = target.copy()
    source[0, 0] = np.nan
    source[0, 1] = -1.0
    aligned = align_disparity(source, target, np.ones(target.shape, bool))
    assert np.isnan(aligned[0, 0]) and np.isnan(aligned[0, 1])
    assert np.isfinite(aligned[1:]).all() and not np.any(aligned == 0)


def test_completed_depth_takes_the_render_where_seen_and_the_estimate_elsewhere():
    truth = ramp_depth()
    seen = np.zeros(truth.shape, bool)
    seen[:, :25] = True
    rendered = np.where(seen, truth, np.nan).astype(np.float32)
    rendered[3, 3] = 0.0  # a seen pixel whose render is empty takes the estimate
    estimate = 1.0 / (0.3 / truth + 0.2)
    estimate[10, 40] = np.nan  # an unseen pixel without an estimate stays unknown
    out = completed_depth(rendered, seen, estimate)
    assert out.dtype == np.float32 and not np.any(out == 0)
    rendered_ok = seen & (rendered > 0)
    assert np.array_equal(out[rendered_ok], rendered[rendered_ok])
    unseen = ~seen
    unseen[10, 40] = False
    assert np.allclose(out[unseen], truth[unseen], rtol=1e-4)
    assert out[3, 3] == pytest.approx(truth[3, 3], rel=1e-4)
    assert np.isnan(out[10, 40])
    without = completed_depth(rendered, seen, None)
    assert np.isnan(without[:, 25:]).all() and np.isnan(without[3, 3])


def test_depth_normals_of_a_tilted_plane():
    cam = Camera(intrinsics_from_fov(64, 48, 60.0), 64, 48, np.eye(4))
    normal = np.array([0.3, -0.2, -1.0])
    normal /= np.linalg.norm(normal)  # facing the camera (negative z)
    offset = -2.0  # n . x = offset, so x = (0, 0, 2 / |n_z|) lies on it
    u, v = np.meshgrid(np.arange(64), np.arange(48))
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(cam.K).T
    depth = offset / (rays @ normal)
    depth[20, 30] = np.nan
    normals = depth_normals(depth, cam)
    inner = np.isfinite(normals).all(-1)
    assert np.isnan(normals[0]).all() and np.isnan(normals[:, -1]).all(), "borders have no neighbours"
    assert np.isnan(normals[20, 30]).all() and np.isnan(normals[20, 31]).all() and np.isnan(normals[21, 30]).all()
    assert inner.sum() > 0.9 * (62 * 46 - 5)
    assert np.abs(normals[inner] - normal).max() < 1e-3


def wall_cameras() -> list[Camera]:
    """Three cameras in the box room looking obliquely at its +x wall."""
    K = intrinsics_from_fov(W, H, 60.0)
    cams = []
    for i, y in enumerate((-0.45, -0.15, 0.15)):
        eye = np.array([0.2, y, 1.2])
        w2c = look_at(eye, np.array([2.0, y + 1.2, 1.0]), np.array([0.0, 0.0, 1.0]))
        cams.append(Camera(K, W, H, w2c, name=f"wall_{i}"))
    return cams


def test_stereo_completes_the_unseen_half_of_a_generated_view():
    cams = wall_cameras()
    renders = [box_room.render(c) for c in cams]
    images = [(rgb * 255 + 0.5).astype(np.uint8) for rgb, _ in renders]
    truth = [d for _, d in renders]
    seen = np.zeros((H, W), bool)
    seen[:, : W // 2] = True
    rendered = [np.where(seen, d, np.nan) for d in truth]
    config = DepthInitConfig(backend=DepthBackendKind.MVS)
    notes: list[str] = []
    estimates = estimate_generated_depth(
        images[1:], cams[1:], rendered[1:], [seen, seen], config,
        reference_images=images[:1], reference_cameras=cams[:1], note=notes.append,
    )  # fmt: skip
    assert notes and "mvs" in notes[0]
    assert estimates[0] is not None
    out = completed_depth(rendered[1], seen, estimates[0])
    unseen = ~seen
    known = unseen & np.isfinite(out)
    assert known.sum() > 0.5 * unseen.sum(), "most of the unseen half gets a depth"
    error = np.abs(out[known] - truth[1][known]) / truth[1][known]
    assert np.median(error) < 0.01 and np.mean(error < 0.05) > 0.95
    assert not np.any(out == 0)


def test_monocular_disparity_is_aligned_on_the_seen_pixels(monkeypatch):
    cams = wall_cameras()[:2]
    truth = [box_room.render(c)[1] for c in cams]

    class FakeMonocular:
        name = "fake_monocular"

        def estimate_views(self, views, progress=None):
            # Relative disparity of the true depth, as Depth Anything gives: affine in 1 / z.
            out = []
            for view in views:
                depth = truth[[c.name for c in cams].index(view.camera.name)]
                disparity = 3.0 / depth + 0.7
                out.append(DepthEstimate(disparity, DepthKind.DISPARITY, np.ones_like(depth)))
            return out

    def resolve(config, device="cpu"):
        return ResolvedBackend(FakeMonocular(), None)

    monkeypatch.setattr("g4splat.depth_init.select.resolve_backend", resolve)
    seen = [np.zeros((H, W), bool), np.zeros((H, W), bool)]
    seen[0][:, :40] = True  # view 1 sees nothing: its estimate cannot be aligned
    images = [np.zeros((H, W, 3), np.uint8)] * 2
    rendered = [np.where(s, d, np.nan) for s, d in zip(seen, truth)]
    estimates = estimate_generated_depth(images, cams, rendered, seen, DepthInitConfig())
    assert estimates[1] is None
    out = completed_depth(rendered[0], seen[0], estimates[0])
    assert np.allclose(out, truth[0], rtol=1e-4)


def test_stereo_without_any_seen_pixel_gives_no_estimate():
    cams = wall_cameras()[:2]
    images = [(box_room.render(c)[0] * 255).astype(np.uint8) for c in cams]
    nothing = [np.zeros((H, W), bool)] * 2
    rendered = [np.full((H, W), np.nan)] * 2
    config = DepthInitConfig(backend=DepthBackendKind.MVS)
    assert estimate_generated_depth(images, cams, rendered, nothing, config) == [None, None]
