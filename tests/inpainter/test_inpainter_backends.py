"""The inpaint backends on analytic images."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import (
    CameraSpec,
    InpaintImages,
    InpaintParameters,
    InpaintRequest,
    TargetView,
)

from g4splat_inpainter.backends import DIFFUSION_PACKAGES, BackendUnavailable, load_backend
from g4splat_inpainter.backends.mock import mock_fill


def _camera(width: int = 32, height: int = 24) -> Camera:
    return Camera(
        K=intrinsics_from_fov(width, height, 60.0),
        width=width,
        height=height,
        world_to_camera=look_at(np.array([0.0, 0.0, -2.0]), np.zeros(3), np.array([0.0, -1.0, 0.0])),
    )


def _request(backend: InpainterBackend, seed: int, n_targets: int, **params) -> InpaintRequest:
    spec = CameraSpec.from_camera(_camera())
    return InpaintRequest(
        request_id="rq-test",
        job_id="job",
        backend=backend,
        seed=seed,
        targets=[TargetView(image=f"t/{i}.png", mask=f"m/{i}.png", camera=spec) for i in range(n_targets)],
        parameters=InpaintParameters(**params),
    )


def _hole_mask(height: int, width: int) -> np.ndarray:
    seen = np.ones((height, width), dtype=bool)
    seen[8:16, 10:20] = False
    return seen


def test_mock_keeps_seen_pixels_and_fills_holes_with_its_pattern():
    rng = np.random.default_rng(0)
    renders = tuple(rng.integers(0, 256, (24, 32, 3), dtype=np.uint8) for _ in range(2))
    seen = (_hole_mask(24, 32), np.zeros((24, 32), dtype=bool))
    images = InpaintImages(references=(), targets=renders, seen=seen)
    out = load_backend(InpainterBackend.MOCK, None).inpaint(_request(InpainterBackend.MOCK, 7, 2), images)

    assert len(out) == 2
    for index, (image, render, mask) in enumerate(zip(out, renders, seen)):
        assert image.dtype == np.uint8 and image.shape == render.shape
        np.testing.assert_array_equal(image[mask], render[mask])
        np.testing.assert_array_equal(image[~mask], mock_fill(7, index, 24, 32)[~mask])


def test_mock_pattern_depends_on_seed_and_target():
    a = mock_fill(1, 0, 8, 8)
    assert not np.array_equal(a, mock_fill(2, 0, 8, 8))
    assert not np.array_equal(a, mock_fill(1, 1, 8, 8))
    np.testing.assert_array_equal(a, mock_fill(1, 0, 8, 8))


def test_opencv_fills_a_hole_in_a_flat_image_with_its_colour():
    render = np.full((24, 32, 3), (40, 120, 200), dtype=np.uint8)
    seen = _hole_mask(24, 32)
    render[~seen] = 0
    out = load_backend(InpainterBackend.OPENCV, None).inpaint(
        _request(InpainterBackend.OPENCV, 0, 1), InpaintImages(references=(), targets=(render,), seen=(seen,))
    )[0]
    np.testing.assert_array_equal(out[seen], render[seen])
    # Telea extrapolates with image gradients estimated in 8 bits: a few levels of rounding.
    assert np.abs(out[~seen].astype(int) - np.array([40, 120, 200])).max() <= 3


def test_opencv_fill_follows_a_ramp_across_the_hole():
    ramp = np.linspace(0, 255, 32).astype(np.uint8)
    render = np.repeat(np.repeat(ramp[None, :, None], 24, axis=0), 3, axis=2)
    seen = _hole_mask(24, 32)
    render[~seen] = 255
    radius = 5
    out = load_backend(InpainterBackend.OPENCV, None).inpaint(
        _request(InpainterBackend.OPENCV, 0, 1, opencv_radius_px=float(radius)),
        InpaintImages(references=(), targets=(render,), seen=(seen,)),
    )[0]
    hole = out[8:16, 10:20, 0].astype(int)
    # Telea averages the seen pixels within `radius` of the hole: its values stay in their range.
    assert hole.min() >= int(ramp[10 - radius]) and hole.max() <= int(ramp[19 + radius])
    # ...and the left-to-right increase of the ramp carries across the hole.
    assert (hole[:, -1] > hole[:, 0]).all()


@pytest.mark.parametrize("backend", list(DIFFUSION_PACKAGES))
def test_diffusion_backends_without_a_weights_folder_are_refused_by_name(backend):
    with pytest.raises(BackendUnavailable, match=backend.value):
        load_backend(backend, None)
