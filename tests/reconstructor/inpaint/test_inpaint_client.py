"""The inpaint client: in-process answers, stored answers reused, a clear timeout."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintResult, InpaintTimings, save_result, write_rgb_png

from g4splat.inpaint import (
    InpaintClient,
    InpaintFailed,
    InpaintTarget,
    InpaintTimeout,
    InProcessTransport,
    QueueTransport,
    in_process_client,
)
from g4splat_inpainter.backends.mock import mock_fill


def _target(seed: int = 0) -> InpaintTarget:
    rng = np.random.default_rng(seed)
    seen = np.ones((12, 16), dtype=bool)
    seen[3:9, 4:12] = False
    camera = Camera(K=intrinsics_from_fov(16, 12, 60.0), width=16, height=12, world_to_camera=np.eye(4))
    return InpaintTarget(image=rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), seen=seen, camera=camera)


def test_in_process_mock_answers_with_its_pattern():
    target = _target()
    out = InpaintClient(InProcessTransport()).inpaint(InpainterBackend.MOCK, 5, [target, target])
    assert len(out.images) == 2
    for index, image in enumerate(out.images):
        np.testing.assert_array_equal(image[target.seen], target.image[target.seen])
        np.testing.assert_array_equal(image[~target.seen], mock_fill(5, index, 12, 16)[~target.seen])


def test_the_request_id_is_stable_for_the_same_question():
    client = InpaintClient(InProcessTransport())
    first = client.inpaint(InpainterBackend.MOCK, 5, [_target()])
    assert client.inpaint(InpainterBackend.MOCK, 5, [_target()]).request_id == first.request_id
    assert client.inpaint(InpainterBackend.MOCK, 6, [_target()]).request_id != first.request_id
    assert client.inpaint(InpainterBackend.MOCK, 5, [_target(1)]).request_id != first.request_id


def test_a_refused_backend_raises_inpaint_failed(tmp_path):
    with pytest.raises(InpaintFailed, match="see3d"):
        InpaintClient(InProcessTransport(tmp_path)).inpaint(InpainterBackend.SEE3D, 0, [_target()])


def test_queue_transport_times_out_clearly_when_no_worker_answers(tmp_path):
    transport = QueueTransport(tmp_path, "memory://", timeout_s=0.3, poll_s=0.05)
    with pytest.raises(InpaintTimeout, match=r"inpaint\.opencv.*g4splat worker inpaint --backend opencv"):
        InpaintClient(transport, job_id="j1").inpaint(InpainterBackend.OPENCV, 0, [_target()])
    requests = list((tmp_path / "jobs" / "j1" / "inpaint").iterdir())
    assert len(requests) == 1 and (requests[0] / "request.json").is_file()


class RecordingTransport:
    def __init__(self):
        self.requests = []

    def run(self, request, images):
        self.requests.append(request)
        return list(images.targets), InpaintTimings(inpaint_s=0.0, total_s=0.0)


def test_queue_transport_reuses_a_stored_answer_without_sending(tmp_path):
    target = _target()
    recorder = RecordingTransport()
    InpaintClient(recorder, job_id="j1").inpaint(InpainterBackend.MOCK, 2, [target])
    request = recorder.requests[0]
    stored = np.full((12, 16, 3), 17, dtype=np.uint8)
    write_rgb_png(tmp_path, request.completed_ref(0), stored)
    save_result(
        tmp_path,
        InpaintResult(
            request_id=request.request_id,
            job_id="j1",
            backend=InpainterBackend.MOCK,
            completed=[str(request.completed_ref(0))],
            timings=InpaintTimings(inpaint_s=0.0, total_s=0.0),
        ),
        request,
    )
    # A broker URL nothing listens on: the answer must come from the store alone.
    transport = QueueTransport(tmp_path, "redis://127.0.0.1:1/0", timeout_s=0.1)
    out = InpaintClient(transport, job_id="j1").inpaint(InpainterBackend.MOCK, 2, [target])
    assert out.request_id == request.request_id
    np.testing.assert_array_equal(out.images[0], stored)


def test_the_in_process_client_answers_here_for_the_local_job():
    """What `g4splat run` passes its stages through the job context."""
    target = _target()
    client = in_process_client()
    out = client.inpaint(InpainterBackend.MOCK, 5, [target])
    assert client.job_id == "local"
    assert len(out.images) == 1 and out.images[0].shape == (12, 16, 3)
    np.testing.assert_array_equal(out.images[0][target.seen], target.image[target.seen])
