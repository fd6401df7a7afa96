"""Fixtures of the integration tests: the service as real processes, a tiny scene as a zip."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from service_processes import ServiceProcesses


@pytest.fixture
def service_processes(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[ServiceProcesses]:
    """Processes of one test, none started yet; all stopped (and logs shown on failure) after it."""
    service = ServiceProcesses(tmp_path / "service")
    yield service
    service.stop_all()
    report = getattr(request.node, "rep_call", None)
    if report is not None and report.failed:
        print(service.tails())


@pytest.fixture(scope="session")
def native_rasterizer() -> None:
    """Build the native CPU rasterizer before any worker needs it (a no-op when it is built).

    Built in this process's environment, which the workers inherit: torch runs the first
    `ninja` on PATH, and two ninja versions take each other's builds for stale.
    """
    cmd = [sys.executable, "-m", "g4splat.render.cpu_backend", "--build"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired:
        raise RuntimeError(
            "building the native rasterizer took over 600 s; a build killed half-way leaves a stale "
            "'lock' file in its build folder (see g4splat.render.cpu_backend.extension_root)"
        ) from None
    if done.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` failed:\n{done.stderr[-2000:]}")


@pytest.fixture(scope="session")
def scene_zip(native_rasterizer: None, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny procedural posed scene (images/, sparse/0, split.json), zipped as an upload."""
    root = tmp_path_factory.mktemp("scene")
    scene = root / "scene"
    cmd = [str(Path(sys.executable).parent / "g4splat"), "scene", "synth", "--out", str(scene),
           "--views", "20", "--width", "160", "--height", "120"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` failed:\n{done.stderr}")
    archive = root / "scene.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(scene.rglob("*")):
            rel = path.relative_to(scene)
            if path.is_file() and rel.parts[0] in ("images", "sparse", "split.json"):
                zf.write(path, rel.as_posix())
    return archive

