"""Job records and a store with a fake clock, for the tests of the store and the leases."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

from g4splat_shared.artifact_store import JobStore
from g4splat_shared.enums import Method, Preset
from g4splat_shared.jobs import InputKind, JobInput, JobRecord, new_job_id


class FakeClock:
    """A UTC clock that moves only when told (`advance`)."""

    def __init__(self) -> None:
        self.now = datetime(2025, 1, 1, tzinfo=UTC)

    def __call__(self) -> datetime:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += timedelta(seconds=seconds)


def make_record(owner: str = "alice", job_id: str | None = None, **changes: Any) -> JobRecord:
    data: dict[str, Any] = dict(
        id=job_id or new_job_id(),
        owner=owner,
        method=Method.TWO_DGS,
        preset=Preset.TEST,
        seed=0,
        input=JobInput(kind=InputKind.SCENE, path="input", files=1, images=1, bytes=3, posed=False),
    )
    data.update(changes)
    return JobRecord(**data)


def create_job(store: JobStore, record: JobRecord) -> JobRecord:
    staging = store.new_staging()
    (staging / "input" / "images").mkdir(parents=True)
    (staging / "input" / "images" / "a.png").write_bytes(b"png")
    return store.create(record, staging).record
