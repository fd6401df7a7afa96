"""The diffusion inpainter's image: a worker asked for a backend whose weights are missing
fails at start with the weights check's message; with (tiny) weights mounted it serves the
backend's own queue. The profile services of docker-compose.yml run this image this way, plus a GPU."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.compose, pytest.mark.timeout(3600)]


def _tiny_weights(backend: str, out: Path) -> None:
    """A tiny random model in the published layout, in `out/<backend>/`."""
    cmd = [str(Path(sys.executable).parent / "g4splat"), "weights", "tiny", "--backend", backend, "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` failed:\n{done.stderr}")


def test_the_see3d_worker_needs_its_weights_and_then_serves_its_queue(project, tmp_path):
    # The image was built by the background set-up (conftest.py) with the reconstructor's.
    refused = project.run_inpainter("see3d", weights=None)
    assert project.wait_exit(refused) != 0
    log = project.container_logs(refused)
    assert "cannot serve what it was asked to" in log and "see3d" in log, log

    weights = tmp_path / "weights"
    _tiny_weights("see3d", weights)  # writes weights/see3d/
    serving = project.run_inpainter("see3d", weights=weights)
    deadline = time.monotonic() + 300
    while " ready." not in (log := project.container_logs(serving)):
        assert time.monotonic() < deadline and project.is_running(serving), log
        time.sleep(1)
    assert "inpaint.see3d" in log, log
