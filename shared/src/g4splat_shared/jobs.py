"""The job record: the source of truth about one reconstruction job in the service.

The API writes it (status `queued`) before enqueueing; workers move it through `running` to a
terminal status under a lease. It lives at `ROOT/jobs/<id>/record.json` in the artifact store
(`g4splat_shared.artifact_store.JobStore`), so losing Redis loses no job.
"""

from __future__ import annotations

import hashlib
import re
import uuid
from datetime import UTC, datetime
from enum import Enum
from typing import Any

from g4splat_shared.enums import InpainterBackend, Method, Preset, StageStatus
from pydantic import BaseModel, ConfigDict, Field

JOB_ID_PATTERN = re.compile(r"^[0-9a-f]{32}$")


def utc_now() -> datetime:
    return datetime.now(UTC)


def new_job_id() -> str:
    """A fresh job id: 32 lowercase hex digits (a random UUID), safe as a folder name."""
    return uuid.uuid4().hex


def job_id_for(owner: str, idempotency_key: str) -> str:
    """The job id a keyed submission gets: the same owner and key always give the same id.

    The artifact store publishes a job by renaming its folder into place, which fails when
    the folder exists, so two racing retries of one submission end up with one job.
    """
    digest = hashlib.sha256(f"{owner}\0{idempotency_key}".encode()).hexdigest()
    return digest[:32]


def is_job_id(text: str) -> bool:
    """Whether `text` has the shape of a job id (checked before it becomes part of a path)."""
    return bool(JOB_ID_PATTERN.fullmatch(text))


class JobStatus(str, Enum):
    """Where a job is in its life. `succeeded`, `failed` and `canceled` are final."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELED = "canceled"

    @property
    def is_terminal(self) -> bool:
        return self in (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELED)


class InputKind(str, Enum):
    """What the user uploaded, after validation."""

    SCENE = "scene"
    VIDEO = "video"


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class JobError(_Frozen):
    """Why a job failed, in a form a client can branch on."""

    code: str = Field(description="Stable machine-readable reason, e.g. 'bad_input' or 'worker_lost'.")
    message: str = Field(description="One line a person can act on.")


class Lease(_Frozen):
    """The claim of one worker attempt on a job; another worker may take over once it expires."""

    holder: str = Field(description="Who holds it: a worker-chosen id unique to the attempt's process.")
    attempt: int = Field(ge=1, description="The attempt number this lease belongs to (1 for the first).")
    expires_at: datetime = Field(description="UTC time after which the lease counts as abandoned.")


class StageTiming(_Frozen):
    """One pipeline stage as the job record shows it."""

    name: str = Field(description="Stage name, e.g. 'ingest', 'train', 'mesh'.")
    status: StageStatus = Field(StageStatus.PENDING, description="Where the stage is.")
    started_at: datetime | None = Field(None, description="UTC start of its latest run.")
    seconds: float | None = Field(None, ge=0.0, description="Wall time of its latest finished run.")
    threads: int | None = Field(None, ge=1, description="CPU threads its latest run was given (times depend on it).")


class ArtifactRef(_Frozen):
    """One published output file of a job (under `ROOT/jobs/<id>/out/`)."""

    name: str = Field(description="File name, e.g. 'mesh.glb'.")
    size: int = Field(ge=0, description="Size in bytes.")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="SHA-256 of the content, lowercase hex.")


class JobInput(_Frozen):
    """The validated upload, stored under `ROOT/jobs/<id>/input/`."""

    kind: InputKind = Field(description="A scene folder or a video file.")
    path: str = Field(
        description="Path relative to the job folder that the pipeline takes as its input: "
        "'input' for a scene folder, 'input/<file>' for a video."
    )
    files: int = Field(ge=0, description="Number of files stored (images, model files, the video).")
    images: int = Field(ge=0, description="Number of images (0 for a video).")
    bytes: int = Field(ge=0, description="Total stored size in bytes.")
    posed: bool = Field(description="Whether the scene came with poses (sparse/0 or transforms.json).")


class JobRecord(_Frozen):
    """Everything the service knows about one job. Frozen: change it with `evolve`."""

    id: str = Field(pattern=JOB_ID_PATTERN.pattern, description="Job id (32 hex digits).")
    owner: str = Field(min_length=1, description="Owner name of the API key that submitted it.")
    status: JobStatus = Field(JobStatus.QUEUED, description="Where the job is in its life.")
    method: Method = Field(description="Which pipeline runs.")
    preset: Preset = Field(description="Compute budget.")
    seed: int = Field(ge=0, description="Seed of every random stage.")
    views: int | None = Field(None, ge=1, description="Number of training views to pick; None keeps all.")
    inpainter: InpainterBackend | None = Field(None, description="Inpainting backend; None: the pipeline's default.")
    input: JobInput = Field(description="The validated upload.")
    created_at: datetime = Field(default_factory=utc_now, description="UTC creation time.")
    updated_at: datetime = Field(default_factory=utc_now, description="UTC time of the latest change.")
    stage: str | None = Field(None, description="The stage running now (or the last one that ran).")
    progress: float = Field(0.0, ge=0.0, le=1.0, description="Overall progress, 0..1.")
    stages: list[StageTiming] = Field(default_factory=list, description="Per-stage status and timings, in order.")
    error: JobError | None = Field(None, description="Set when the job failed.")
    cancel_requested: bool = Field(False, description="A cancel was asked for; workers stop at the next check.")
    lease: Lease | None = Field(None, description="The current worker attempt's lease, if any.")
    attempts: int = Field(0, ge=0, description="How many times a worker has started this job.")
    idempotency_key: str | None = Field(None, description="The submission's Idempotency-Key header, if any.")
    artifacts: list[ArtifactRef] = Field(default_factory=list, description="Published outputs.")

    def evolve(self, **changes: Any) -> JobRecord:
        """A validated copy with `changes` applied (`model_copy(update=...)` skips validation)."""
        data = {name: getattr(self, name) for name in type(self).model_fields}
        data.update(changes)
        return type(self).model_validate(data)

