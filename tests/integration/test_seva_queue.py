"""Tiny SEVA weights behind a real inpaint worker on `inpaint.seva`: a room's three generative
loops and a single photo's surrounding views are generated through the queue, both reach a mesh,
and report.html shows SEVA's completions."""

from __future__ import annotations

import io
import json
import re
import zipfile

import numpy as np
import pytest
from g4splat_shared.inpaint_protocol import INPAINT_TASK, InpaintRequest, load_result
from PIL import Image
from service_client import download, submit, wait_final

from g4splat_inpainter.weights import write_tiny_weights

pytestmark = pytest.mark.integration


def _photo_zip(path):
    rng = np.random.default_rng(0)
    pixels = np.clip(rng.normal(128, 40, (120, 160, 3)), 0, 255).astype(np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("room.png", buffer.getvalue())
    return path


def test_room_and_single_photo_inpaint_through_the_seva_queue(service_processes, scene_zip, tmp_path):
    weights = tmp_path / "weights"
    write_tiny_weights("seva", weights / "seva")
    service = service_processes
    service.extra_env.update(G4SPLAT_INPAINT_BACKENDS="seva", G4SPLAT_WEIGHTS_DIR=str(weights))
    service.start_redis()
    service.start_api()
    service.start_inpaint_worker(ready_timeout_s=600)
    service.start_reconstruct_worker()

    room = submit(service.api_url, scene_zip, method="g4splat", inpainter="seva")
    single = submit(service.api_url, _photo_zip(tmp_path / "photo.zip"), method="g4splat", inpainter="seva")
    room = wait_final(service.api_url, room["id"], timeout_s=1500)
    single = wait_final(service.api_url, single["id"], timeout_s=900)
    assert room["status"] == "succeeded", room
    assert single["status"] == "succeeded", single
    for job in (room, single):
        assert len(download(service.api_url, job, "mesh.glb")) > 0

    requests = {
        job["id"]: sorted((service.store_root / "jobs" / job["id"] / "inpaint").glob("*/request.json"))
        for job in (room, single)
    }
    assert len(requests[room["id"]]) == 3, "one request per generative loop"
    assert len(requests[single["id"]]) == 4, "the surrounding views, then one request per loop"
    for paths in requests.values():
        for path in paths:
            request = InpaintRequest.model_validate_json(path.read_text())
            assert request.backend.value == "seva" and len(request.references) >= 1
            result = load_result(service.store_root, request)
            assert result is not None and result.succeeded and len(result.completed) == len(request.targets)
    log = service.log_path("inpaint-worker").read_text(errors="replace")
    assert len(re.findall(rf"Task {re.escape(INPAINT_TASK)}\[[^\]]+\] succeeded in", log)) == 7

    for job in (room, single):
        out = service.store_root / "jobs" / job["id"] / "out"
        page = (out / "report.html").read_text()
        pictures = re.findall(r"src='([^']*completed\.png)'", page)
        assert pictures and all((out / p).is_file() for p in pictures)
        assert page.count("seva") >= 3
    manifest = json.loads((service.store_root / "jobs" / single["id"] / "out" / "manifest.json").read_text())
    ingest = next(s for s in manifest["stages"] if s["name"] == "ingest")
    assert ingest["summary"]["input"] == "single_photo" and ingest["summary"]["single_view"]["backend"] == "seva"
