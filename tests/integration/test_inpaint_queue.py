"""An inpaint request through Redis to a real inpaint worker (mock backend), and its idempotency."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import INPAINT_TASK, InpaintRequest, inpaint_queue, load_result, resolve_ref

from g4splat.inpaint import InpaintClient, InpaintTarget, InpaintTimeout, QueueTransport
from g4splat.worker.celery_app import celery_for
from g4splat_inpainter.backends.mock import mock_fill

pytestmark = pytest.mark.integration


def _target() -> InpaintTarget:
    rng = np.random.default_rng(11)
    seen = np.ones((24, 32), dtype=bool)
    seen[6:18, 8:24] = False
    camera = Camera(K=intrinsics_from_fov(32, 24, 60.0), width=32, height=24, world_to_camera=np.eye(4))
    return InpaintTarget(image=rng.integers(0, 256, (24, 32, 3), dtype=np.uint8), seen=seen, camera=camera)


def _answered(service) -> int:
    """How many inpaint messages the worker has finished (Celery logs one line per task)."""
    log = service.log_path("inpaint-worker").read_text(errors="replace")
    return len(re.findall(rf"Task {re.escape(INPAINT_TASK)}\[[^\]]+\] succeeded in", log))


def _wait_for(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return False


def test_a_request_round_trips_through_the_queue_once(service_processes):
    service = service_processes
    service.start_redis()
    service.start_inpaint_worker()
    transport = QueueTransport(service.store_root, service.redis_url, timeout_s=60, poll_s=0.05)
    client = InpaintClient(transport, job_id="job1")
    target = _target()

    first = client.inpaint(InpainterBackend.MOCK, 9, [target, target])
    for index, image in enumerate(first.images):
        np.testing.assert_array_equal(image[target.seen], target.image[target.seen])
        np.testing.assert_array_equal(image[~target.seen], mock_fill(9, index, 24, 32)[~target.seen])

    request_ref = f"jobs/job1/inpaint/{first.request_id}/request.json"
    completed = resolve_ref(service.store_root, f"jobs/job1/inpaint/{first.request_id}/completed/000.png")
    stamp = completed.stat().st_mtime_ns
    # The same question again: answered from the store, nothing sent.
    again = client.inpaint(InpainterBackend.MOCK, 9, [target, target])
    assert again.request_id == first.request_id
    np.testing.assert_array_equal(again.images[0], first.images[0])
    # A redelivered message: the worker answers it from the stored result, writing nothing.
    assert _wait_for(lambda: _answered(service) == 1, 10)
    celery_for(service.redis_url, 3600).send_task(INPAINT_TASK, args=[request_ref], queue=inpaint_queue("mock"))
    assert _wait_for(lambda: _answered(service) == 2, 30), service.tail("inpaint-worker")
    assert completed.stat().st_mtime_ns == stamp
    request = InpaintRequest.model_validate_json(resolve_ref(service.store_root, request_ref).read_text())
    result = load_result(service.store_root, request)
    assert result.succeeded and len(result.completed) == 2


def test_a_backend_nobody_serves_times_out_with_a_clear_error(service_processes):
    service = service_processes
    service.start_redis()
    transport = QueueTransport(service.store_root, service.redis_url, timeout_s=1.0, poll_s=0.05)
    with pytest.raises(InpaintTimeout, match="inpaint.opencv"):
        InpaintClient(transport, job_id="job2").inpaint(InpainterBackend.OPENCV, 0, [_target()])
