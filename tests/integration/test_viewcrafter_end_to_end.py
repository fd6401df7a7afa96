"""`g4splat run --inpainter viewcrafter` with tiny weights written by `g4splat weights tiny`:
in one process, and as a job over HTTP whose loops inpaint through the `inpaint.viewcrafter`
queue served by a real inpaint worker. Both end with a mesh and a report showing the
completions, whose seen pixels are the renders'."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from g4splat_shared.inpaint_protocol import INPAINT_TASK, InpaintRequest, load_result
from service_client import download, submit, wait_final

from g4splat.generative import files

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(1800)]


def _g4splat(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "g4splat.cli", *args], capture_output=True, text=True, env=env, timeout=1500
    )


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    done = _g4splat("weights", "tiny", "--backend", "viewcrafter", "--out", str(root))
    assert done.returncode == 0, done.stderr
    assert _g4splat("weights", "check", "--backend", "viewcrafter", str(root)).returncode == 0
    return root


def _assert_report_shows_the_completions(out):
    report = (out / "report.html").read_text()
    assert report.count("<th>inpainter</th><td>viewcrafter</td>") == 3
    for k in (1, 2, 3):
        record = files.load_inpaint_record(out, k)
        assert record is not None and record.backend == "viewcrafter" and record.views
        for view in record.views:
            assert f"{view.name} completion" in report
            render = files.read_png(files.view_file(out, k, view.name, "render.png"))
            seen = files.read_mask(files.view_file(out, k, view.name, "mask.png"))
            completed = files.read_png(files.view_file(out, k, view.name, "completed.png"))
            np.testing.assert_array_equal(completed[seen], render[seen])
            assert not np.array_equal(completed[~seen], render[~seen]), "the unseen pixels were painted"


def test_run_in_process(scene_zip, tiny_weights, tmp_path):
    out = tmp_path / "out"
    start = time.perf_counter()
    done = _g4splat(
        "run", "--input", str(scene_zip), "--out", str(out), "--method", "g4splat", "--preset", "test",
        "--inpainter", "viewcrafter", "--weights-dir", str(tiny_weights), "--quiet",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    print(f"in-process viewcrafter: {time.perf_counter() - start:.1f} s")
    assert (out / "mesh.glb").stat().st_size > 0
    _assert_report_shows_the_completions(out)


def test_run_through_the_queue(service_processes, scene_zip, tiny_weights):
    service = service_processes
    service.extra_env.update(G4SPLAT_INPAINT_BACKENDS="viewcrafter", G4SPLAT_WEIGHTS_DIR=str(tiny_weights))
    service.start_redis()
    service.start_api()
    service.start_inpaint_worker(ready_timeout_s=600)
    service.start_reconstruct_worker()

    start = time.perf_counter()
    job = submit(service.api_url, scene_zip, method="g4splat", inpainter="viewcrafter")
    job = wait_final(service.api_url, job["id"], timeout_s=1500)
    assert job["status"] == "succeeded", job
    print(f"queue viewcrafter: {time.perf_counter() - start:.1f} s")
    assert len(download(service.api_url, job, "mesh.glb")) > 0

    requests = sorted((service.store_root / "jobs" / job["id"] / "inpaint").glob("*/request.json"))
    assert len(requests) == 3
    for path in requests:
        request = InpaintRequest.model_validate_json(path.read_text())
        result = load_result(service.store_root, request)
        assert request.backend.value == "viewcrafter" and result is not None and result.succeeded, result
        assert len(result.completed) == len(request.targets)
    log = service.log_path("inpaint-worker").read_text(errors="replace")
    assert len(re.findall(rf"Task {re.escape(INPAINT_TASK)}\[[^\]]+\] succeeded in", log)) == 3
    _assert_report_shows_the_completions(service.store_root / "jobs" / job["id"] / "out")
