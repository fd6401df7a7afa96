"""`g4splat run --inpainter see3d|diffusers --weights-dir W` with tiny random weights written by
`g4splat weights tiny`: in one process, and through the API, the queues and a real inpaint
worker that loads the weights once. The loop's report shows the completions."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from g4splat_shared.inpaint_protocol import InpaintRequest, load_result
from service_client import submit, wait_final

from g4splat.generative import files

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(3600)]

BACKENDS = ("see3d", "diffusers")
# Few steps and small See3D frames keep a CPU run short; the weights and code paths are the real ones.
FAST = {"G4SPLAT_SEE3D_NUM_INFERENCE_STEPS": "4", "G4SPLAT_SEE3D_IMAGE_SIZE": "128"}


def _g4splat(*args: str, env: dict[str, str] | None = None, timeout: float = 1800) -> subprocess.CompletedProcess:
    merged = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "g4splat.cli", *args], capture_output=True, text=True, env=merged, timeout=timeout
    )


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    for backend in BACKENDS:
        done = _g4splat("weights", "tiny", "--backend", backend, "--out", str(root))
        assert done.returncode == 0, done.stderr
        assert _g4splat("weights", "check", "--backend", backend, str(root)).returncode == 0
    return root


def _assert_loops_completed(out, backend):
    manifest = json.loads((out / "manifest.json").read_text())
    loops = [s for s in manifest["stages"] if s["name"].startswith("loop")]
    assert [s["name"] for s in loops] == ["loop1", "loop2", "loop3"]
    assert all(s["summary"]["inpainter"] == backend for s in loops)
    report = (out / "report.html").read_text()
    for k in (1, 2, 3):
        record = files.load_inpaint_record(out, k)
        assert record is not None and record.backend == backend and record.views
        for view in record.views:
            assert f"{view.name} completion" in report
            render = files.read_png(files.view_file(out, k, view.name, "render.png"))
            seen = files.read_mask(files.view_file(out, k, view.name, "mask.png"))
            completed = files.read_png(files.view_file(out, k, view.name, "completed.png"))
            assert completed.shape == render.shape
            np.testing.assert_array_equal(completed[seen], render[seen])
            assert not np.array_equal(completed[~seen], render[~seen]), "the unseen pixels were painted"


@pytest.mark.parametrize("backend", BACKENDS)
def test_run_in_process_with_tiny_weights(backend, scene_zip, tiny_weights, tmp_path):
    out = tmp_path / "out"
    start = time.perf_counter()
    done = _g4splat(
        "run", "--input", str(scene_zip), "--out", str(out), "--method", "g4splat", "--preset", "test",
        "--inpainter", backend, "--weights-dir", str(tiny_weights), "--quiet", env=FAST,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    print(f"in-process {backend}: {time.perf_counter() - start:.1f} s")
    _assert_loops_completed(out, backend)


def test_run_through_the_queue_with_tiny_weights(service_processes, scene_zip, tiny_weights):
    service = service_processes
    service.extra_env.update(
        G4SPLAT_WEIGHTS_DIR=str(tiny_weights), G4SPLAT_INPAINT_BACKENDS=",".join(BACKENDS), **FAST
    )
    service.start_redis()
    service.start_api()
    service.start_inpaint_worker(ready_timeout_s=900)
    service.start_reconstruct_worker()
    for backend in BACKENDS:
        start = time.perf_counter()
        job = submit(service.api_url, scene_zip, method="g4splat", inpainter=backend)
        job = wait_final(service.api_url, job["id"], timeout_s=1800)
        assert job["status"] == "succeeded", job
        print(f"queue {backend}: {time.perf_counter() - start:.1f} s")
        requests = sorted((service.store_root / "jobs" / job["id"] / "inpaint").glob("*/request.json"))
        assert len(requests) == 3
        for path in requests:
            request = InpaintRequest.model_validate_json(path.read_text())
            result = load_result(service.store_root, request)
            assert request.backend.value == backend and result is not None and result.succeeded
        _assert_loops_completed(service.store_root / "jobs" / job["id"] / "out", backend)
    log = service.log_path("inpaint-worker").read_text(errors="replace")
    assert "unavailable" not in log, "both backends loaded at start"
