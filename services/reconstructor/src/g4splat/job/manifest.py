"""`OUT/manifest.json`: the record of one run (inputs, method, preset, config, seeds, stages)."""

from __future__ import annotations

import platform
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from g4splat_shared.atomic import atomic_write_text
from g4splat_shared.enums import Method, Preset, StageStatus
from pydantic import BaseModel, Field

from g4splat.job.layout import MANIFEST_FILE


def utc_now() -> str:
    return datetime.now(UTC).isoformat()


class StageRecord(BaseModel):
    name: str
    status: StageStatus = StageStatus.PENDING
    started_at: str | None = None
    seconds: float | None = None
    threads: int | None = Field(None, description="CPU threads (torch's pool) the stage ran with: its time depends on it.")
    summary: dict[str, Any] = Field(default_factory=dict, description="The stage's own figures.")
    error: str | None = None


class Manifest(BaseModel):
    """Everything needed to understand and repeat a run."""

    input: str
    method: Method
    preset: Preset
    seed: int
    config: dict[str, Any]
    created_at: str = Field(default_factory=utc_now)
    stages: list[StageRecord] = Field(default_factory=list)
    notes: list[str] = Field(
        default_factory=list,
        description="Fallbacks taken (e.g. a weight-free method used because weights are absent).",
    )
    versions: dict[str, str] = Field(default_factory=dict)

    def stage(self, name: str) -> StageRecord:
        for record in self.stages:
            if record.name == name:
                return record
        record = StageRecord(name=name)
        self.stages.append(record)
        return record

    def save(self, out_dir: Path) -> Path:
        return atomic_write_text(out_dir / MANIFEST_FILE, self.model_dump_json(indent=2) + "\n")

    @classmethod
    def load(cls, out_dir: Path) -> Manifest:
        return cls.model_validate_json((out_dir / MANIFEST_FILE).read_text())


def library_versions() -> dict[str, str]:
    """Versions of the libraries a result depends on (only those already imported)."""
    import importlib.metadata as md

    versions = {"python": platform.python_version()}
    for dist in ("g4splat-reconstructor", "g4splat-shared", "torch", "numpy", "open3d", "pycolmap"):
        try:
            versions[dist] = md.version(dist)
        except md.PackageNotFoundError:
            continue
    return versions
