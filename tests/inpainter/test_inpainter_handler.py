"""Answering stored requests: outputs, idempotency by request id, stored refusals."""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import (
    CameraSpec,
    InpaintImages,
    InpaintRequest,
    TargetView,
    atomic_write_text,
    load_result,
    read_rgb_png,
    resolve_ref,
    write_request_images,
)

from g4splat_inpainter.backends.mock import MockBackend, mock_fill
from g4splat_inpainter.handler import BackendPool, handle_request


class CountingMock(MockBackend):
    calls = 0

    def inpaint(self, request, images):
        CountingMock.calls += 1
        return super().inpaint(request, images)


def _store_request(root, backend=InpainterBackend.MOCK, request_id="rq-1"):
    camera = Camera(K=intrinsics_from_fov(16, 12, 60.0), width=16, height=12, world_to_camera=np.eye(4))
    folder = f"jobs/job1/inpaint/{request_id}"
    request = InpaintRequest(
        request_id=request_id,
        job_id="job1",
        backend=backend,
        seed=3,
        targets=[TargetView(image=f"{folder}/t.png", mask=f"{folder}/m.png", camera=CameraSpec.from_camera(camera))],
    )
    render = np.full((12, 16, 3), 90, dtype=np.uint8)
    seen = np.ones((12, 16), dtype=bool)
    seen[:, 8:] = False
    write_request_images(root, request, InpaintImages(references=(), targets=(render,), seen=(seen,)))
    atomic_write_text(resolve_ref(root, request.request_ref()), request.model_dump_json())
    return request, render, seen


def test_handle_request_writes_the_completion_and_a_result(tmp_path):
    request, render, seen = _store_request(tmp_path)
    result = handle_request(tmp_path, str(request.request_ref()), BackendPool(None))

    assert result.succeeded and result.completed == [str(request.completed_ref(0))]
    assert load_result(tmp_path, request) == result
    out = read_rgb_png(tmp_path, result.completed[0])
    np.testing.assert_array_equal(out[seen], render[seen])
    np.testing.assert_array_equal(out[~seen], mock_fill(3, 0, 12, 16)[~seen])


def test_a_second_delivery_is_answered_from_the_store(tmp_path):
    request, _, _ = _store_request(tmp_path)
    pool = BackendPool(None)
    pool._loaded[InpainterBackend.MOCK] = CountingMock()
    CountingMock.calls = 0
    first = handle_request(tmp_path, str(request.request_ref()), pool)
    completed = resolve_ref(tmp_path, first.completed[0])
    mtime = completed.stat().st_mtime_ns
    second = handle_request(tmp_path, str(request.request_ref()), pool)

    assert second == first
    assert CountingMock.calls == 1
    assert completed.stat().st_mtime_ns == mtime


def test_a_refused_backend_is_stored_as_an_error_and_retried_later(tmp_path):
    request, _, _ = _store_request(tmp_path, backend=InpainterBackend.SEE3D)
    pool = BackendPool(tmp_path / "weights")
    result = handle_request(tmp_path, str(request.request_ref()), pool)

    assert not result.succeeded and result.error.code == "backend_unavailable"
    assert "see3d" in result.error.message
    assert load_result(tmp_path, request).error == result.error
    pool._loaded[InpainterBackend.SEE3D] = MockBackend()
    assert handle_request(tmp_path, str(request.request_ref()), pool).succeeded
