"""An inpaint worker asked to serve a backend it cannot load exits at start, saying why."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _start_worker(tmp_path, backend, weights_dir):
    env = {k: v for k, v in os.environ.items() if not k.startswith("G4SPLAT_")}
    env.update(
        G4SPLAT_ARTIFACT_ROOT=str(tmp_path / "store"),
        # Nothing listens here: a worker that got as far as connecting would retry, not exit.
        G4SPLAT_REDIS_URL="redis://127.0.0.1:9/0",
        G4SPLAT_WEIGHTS_DIR=str(weights_dir),
    )
    argv = [sys.executable, "-m", "g4splat.cli", "worker", "inpaint", "--backend", backend, "--pool", "solo"]
    return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("backend", ["see3d", "diffusers"])
def test_a_worker_without_the_weights_of_its_backend_fails_at_start(tmp_path, backend):
    done = _start_worker(tmp_path, backend, tmp_path / "weights")
    assert done.returncode != 0
    assert str(tmp_path / "weights" / backend) in done.stderr
    assert "ready" not in done.stdout + done.stderr
