"""A served job's ingest takes the API's upload limits: an input the API accepted is one the
worker's ingest accepts too, whatever limits the deployment set."""

from __future__ import annotations

from pathlib import Path

from g4splat_shared.enums import Preset

from g4splat.core.settings import Settings
from g4splat.methods.reconstruct import job_config
from g4splat.worker.runtime import ingest_limits


def test_the_worker_ingests_with_the_upload_limits(tmp_path: Path) -> None:
    settings = Settings(
        artifact_root=tmp_path, max_files=7, max_file_bytes=123_456, max_image_pixels=80_000_000, max_zip_ratio=50.0
    )
    ingest = job_config(Preset.CPU, overrides={"ingest": ingest_limits(settings)}).ingest
    limits = ingest.input_limits()
    assert (limits.max_files, limits.max_file_bytes, limits.max_image_pixels, limits.max_zip_ratio) == (
        7, 123_456, 80_000_000, 50.0,
    )
    assert job_config(Preset.CPU).ingest.max_image_pixels != 80_000_000, "the default differs, so the override counts"
