"""A `g4splat` job over HTTP whose three generative loops inpaint through the `inpaint.mock`
queue: three distinct requests answered by a real inpaint worker, then a mesh."""

from __future__ import annotations

import json
import re

import pytest
from g4splat_shared.inpaint_protocol import INPAINT_TASK, InpaintRequest, load_result
from service_client import download, submit, wait_final

from g4splat.generative import files

pytestmark = pytest.mark.integration


def test_three_loops_inpaint_through_the_mock_queue(service_processes, scene_zip):
    service = service_processes
    service.start_redis()
    service.start_api()
    service.start_inpaint_worker()
    service.start_reconstruct_worker()

    job = submit(service.api_url, scene_zip, method="g4splat", inpainter="mock")
    job = wait_final(service.api_url, job["id"], timeout_s=300)
    assert job["status"] == "succeeded", job
    assert [s["name"] for s in job["stages"] if s["name"].startswith("loop")] == ["loop1", "loop2", "loop3"]
    assert len(download(service.api_url, job, "mesh.glb")) > 0

    requests = sorted((service.store_root / "jobs" / job["id"] / "inpaint").glob("*/request.json"))
    assert len(requests) == 3
    out = service.store_root / "jobs" / job["id"] / "out"
    recorded = [files.load_inpaint_record(out, k) for k in (1, 2, 3)]
    for path in requests:
        request = InpaintRequest.model_validate_json(path.read_text())
        assert request.backend.value == "mock" and request.job_id == job["id"]
        result = load_result(service.store_root, request)
        assert result is not None and result.succeeded and len(result.completed) == len(request.targets)
    stored_ids = {InpaintRequest.model_validate_json(p.read_text()).request_id for p in requests}
    assert stored_ids == {r.request_id for r in recorded}, "each loop kept the id of its own request"
    log = service.log_path("inpaint-worker").read_text(errors="replace")
    assert len(re.findall(rf"Task {re.escape(INPAINT_TASK)}\[[^\]]+\] succeeded in", log)) == 3
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["method"] == "g4splat" and manifest["config"]["generative"]["loops"] == 3
