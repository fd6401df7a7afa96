"""The inpainter timing of scripts/gpu_check.py, on tiny random models on the CPU."""

from __future__ import annotations

import pytest
from g4splat_shared.enums import InpainterBackend

from g4splat_inpainter.gpu_timing import PAPER_REQUESTS, RequestShape, time_backend, timing_request
from g4splat_inpainter.runtime import RuntimeOptions


def test_paper_requests_are_the_issue_sizes():
    assert PAPER_REQUESTS[InpainterBackend.SEE3D] == RequestShape(5, 10, 512, 512)
    assert PAPER_REQUESTS[InpainterBackend.SEVA].references + PAPER_REQUESTS[InpainterBackend.SEVA].targets == 21
    viewcrafter = PAPER_REQUESTS[InpainterBackend.VIEWCRAFTER]
    assert (viewcrafter.references + viewcrafter.targets, viewcrafter.height, viewcrafter.width) == (25, 320, 512)


def test_viewcrafter_is_timed_with_its_320x512_release():
    from g4splat_inpainter.backends.viewcrafter.config import preset
    from g4splat_inpainter.gpu_timing import FULL_MODELS

    config = preset(FULL_MODELS[InpainterBackend.VIEWCRAFTER])
    request = PAPER_REQUESTS[InpainterBackend.VIEWCRAFTER]
    assert (config.frames, config.height, config.width) == (request.references + request.targets, request.height, request.width)


def test_timing_requests_half_seen_with_one_camera_per_view():
    request, images = timing_request(InpainterBackend.SEE3D, RequestShape(2, 3, 32, 16), steps=4)
    assert len(request.references) == 2 and len(request.targets) == 3
    assert request.parameters.num_inference_steps == 4
    assert images.targets[0].shape == (16, 32, 3) and images.seen[0][:, :16].all() and not images.seen[0][:, 16:].any()


@pytest.mark.slow
@pytest.mark.parametrize("backend", [InpainterBackend.SEE3D, InpainterBackend.DIFFUSERS, InpainterBackend.VIEWCRAFTER])
def test_tiny_backends_are_timed_on_the_cpu(backend):
    row = time_backend(backend, "tiny", RuntimeOptions(), steps=1)
    assert "error" not in row, row
    assert row["outputs_ok"] and row["seconds_per_request"] > 0 and row["load_s"] > 0
    assert "peak_gpu_memory_gb" not in row


def test_a_backend_without_its_package_is_reported_as_skipped(monkeypatch):
    from g4splat_inpainter.backends import DIFFUSION_PACKAGES

    monkeypatch.setitem(DIFFUSION_PACKAGES, InpainterBackend.SEVA, "g4splat_inpainter.backends.absent")
    row = time_backend(InpainterBackend.SEVA, "tiny", RuntimeOptions())
    assert "not part of this installation" in row["skipped"]
