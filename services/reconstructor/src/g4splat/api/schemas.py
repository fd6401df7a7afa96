"""What the API accepts and returns (the OpenAPI schema is generated from these models)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import UploadFile
from g4splat_shared.artifact_store import ARTIFACT_ARCHIVES
from g4splat_shared.enums import InpainterBackend, Method, Preset
from g4splat_shared.jobs import InputKind, JobError, JobRecord, JobStatus, StageTiming
from pydantic import BaseModel, ConfigDict, Field
from pydantic.json_schema import SkipJsonSchema

MAX_SEED = 2**31 - 1
MAX_VIEWS = 10_000
MAX_PAGE = 200


def omit_default(schema: dict[str, object]) -> None:
    """For a field that defaults to None but never takes null: the schema shows no null default."""
    schema.pop("default", None)


def _optional(description: str) -> object:
    """A field that may be left out but is never null: a form cannot send a null, only omit the field."""
    return Field(None, description=description, json_schema_extra=omit_default)


class JobCreate(BaseModel):
    """Options of a new job (multipart form fields, or one JSON `options` field).

    Unknown names are refused by the route, which sees the whole form (this model also
    parses the form, whose other fields are the files).
    """

    method: Method | SkipJsonSchema[None] = _optional("Which pipeline runs; the server default when omitted.")
    preset: Preset | SkipJsonSchema[None] = _optional("Compute budget; the server default when omitted.")
    views: Annotated[int, Field(ge=1, le=MAX_VIEWS)] | SkipJsonSchema[None] = _optional(
        "Number of spread-out training views to pick; all when omitted."
    )
    inpainter: InpainterBackend | SkipJsonSchema[None] = _optional(
        "Inpainting backend of the generative loop; the pipeline default when omitted."
    )
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Seed of every random stage.")


class JobForm(JobCreate):
    """The multipart body of a submission: the files, and the options as fields or as one JSON field.

    Unknown fields are refused (422 `unknown_field`), so a misspelt option is never ignored.
    """

    model_config = ConfigDict(extra="forbid")

    files: list[UploadFile] = Field(
        min_length=1, description="Images (JPEG/PNG, many), or one zip (a scene folder or images), or one video."
    )
    options: str | SkipJsonSchema[None] = _optional("The options as one JSON object (instead of separate form fields).")

    def fields(self) -> JobCreate:
        """The options sent as separate form fields (those left out unset)."""
        return JobCreate.model_validate(self.model_dump(include=set(JobCreate.model_fields), exclude_unset=True))


class InputPublic(BaseModel):
    """The accepted upload."""

    kind: InputKind = Field(description="A scene folder (images, optionally poses) or a video.")
    files: int = Field(description="Number of files stored.")
    images: int = Field(description="Number of images (0 for a video).")
    bytes: int = Field(description="Total stored size in bytes.")
    posed: bool = Field(description="Whether poses came with the upload (sparse/0 or transforms.json).")


class ArtifactPublic(BaseModel):
    """One downloadable output."""

    name: str = Field(description="File name, e.g. 'mesh.glb'.")
    size: int | None = Field(description="Size in bytes; null for an archive that is built on first download.")
    sha256: str | None = Field(description="SHA-256 (hex), also the ETag; null for an archive not yet built.")
    url: str = Field(description="Download path (supports Range, ETag and If-None-Match).")


class JobPublic(BaseModel):
    """A job as its owner sees it."""

    id: str = Field(description="Job id (32 hex digits).")
    status: JobStatus = Field(description="Where the job is in its life.")
    method: Method = Field(description="Which pipeline runs.")
    preset: Preset = Field(description="Compute budget.")
    seed: int = Field(description="Seed of every random stage.")
    views: int | None = Field(description="Training views requested; null keeps all.")
    inpainter: InpainterBackend | None = Field(description="Inpainting backend; null: the pipeline default.")
    input: InputPublic = Field(description="What was uploaded, as stored after validation.")
    created_at: datetime = Field(description="UTC creation time.")
    updated_at: datetime = Field(description="UTC time of the latest change.")
    stage: str | None = Field(description="The stage running now (or the last one that ran).")
    progress: float = Field(ge=0.0, le=1.0, description="Overall progress, 0..1.")
    stages: list[StageTiming] = Field(description="Per-stage status and timings, in pipeline order.")
    error: JobError | None = Field(description="Why the job failed (status 'failed' only).")
    cancel_requested: bool = Field(description="A cancel was asked for; a running job stops at its next check.")
    attempts: int = Field(description="How many times a worker has started the job.")
    artifacts: list[ArtifactPublic] = Field(description="Outputs available for download.")
    url: str = Field(description="Path of this job.")
    events_url: str = Field(description="Path of this job's server-sent events stream.")

    @classmethod
    def from_record(cls, record: JobRecord, archives: list[str]) -> JobPublic:
        """`archives`: names from `ARTIFACT_ARCHIVES` whose source folder exists."""
        base = f"/v1/jobs/{record.id}"
        artifacts = [
            ArtifactPublic(name=a.name, size=a.size, sha256=a.sha256, url=f"{base}/artifacts/{a.name}")
            for a in record.artifacts
        ]
        artifacts += [
            ArtifactPublic(name=name, size=None, sha256=None, url=f"{base}/artifacts/{name}")
            for name in ARTIFACT_ARCHIVES
            if name in archives
        ]
        return cls(
            id=record.id,
            status=record.status,
            method=record.method,
            preset=record.preset,
            seed=record.seed,
            views=record.views,
            inpainter=record.inpainter,
            input=InputPublic(
                kind=record.input.kind,
                files=record.input.files,
                images=record.input.images,
                bytes=record.input.bytes,
                posed=record.input.posed,
            ),
            created_at=record.created_at,
            updated_at=record.updated_at,
            stage=record.stage,
            progress=record.progress,
            stages=record.stages,
            error=record.error,
            cancel_requested=record.cancel_requested,
            attempts=record.attempts,
            artifacts=artifacts,
            url=base,
            events_url=f"{base}/events",
        )


class JobsPublic(BaseModel):
    """One page of the caller's jobs, newest first."""

    data: list[JobPublic] = Field(description="The jobs on this page.")
    count: int = Field(description="How many jobs the caller has in all.")
    limit: int = Field(description="Page size asked for.")
    offset: int = Field(description="Position of the first job of this page.")
    next_offset: int | None = Field(description="Offset of the next page; null on the last page.")


class ErrorDetail(BaseModel):
    code: str = Field(description="Stable machine-readable reason, e.g. 'corrupt_image' or 'upload_too_large'.")
    message: str = Field(description="What went wrong and what to do, in one line.")


class ErrorPublic(BaseModel):
    """The body of every error response."""

    error: ErrorDetail = Field(description="The error.")


class HealthPublic(BaseModel):
    status: Literal["ok"] = Field("ok", description="Always 'ok': the process answers.")


class ReadinessPublic(BaseModel):
    """Whether the API can serve: 200 when every dependency answers, 503 otherwise."""

    status: Literal["ready", "unavailable"] = Field(description="'ready' when every check passed.")
    redis: bool = Field(description="Redis (broker and events) answered PING.")
    artifact_store: bool = Field(description="The artifact store root is there and writable.")


class UploadLimitsPublic(BaseModel):
    """What one upload may hold."""

    max_files: int = Field(description="Most files in one upload (or entries in one zip).")
    max_file_bytes: int = Field(description="Largest single file (or zip entry), bytes.")
    max_total_bytes: int = Field(description="Largest upload in all, bytes.")
    max_image_pixels: int = Field(description="Most pixels (width x height) of one image or video frame.")


class OptionsPublic(BaseModel):
    """The choices a new job offers and the server's defaults (what an omitted option becomes)."""

    methods: list[Method] = Field(description="Pipelines a job may name.")
    presets: list[Preset] = Field(description="Compute budgets a job may name.")
    inpainters: list[InpainterBackend] = Field(description="Inpainting backends a job may name.")
    default_method: Method = Field(description="The method of a job that names none.")
    default_preset: Preset = Field(description="The preset of a job that names none.")
    default_inpainter: InpainterBackend = Field(description="The inpainter of a job that names none.")
    default_seed: int = Field(description="The seed of a job that names none.")
    max_views: int = Field(description="Largest 'views' a job may ask for.")
    max_seed: int = Field(description="Largest seed.")
    limits: UploadLimitsPublic = Field(description="Limits on one upload.")
    api_keys_required: bool = Field(description="Whether requests need 'Authorization: Bearer <key>'.")


class CameraViewPublic(BaseModel):
    """A view with a camera: a training photo or a view the generative loop made."""

    kind: Literal["train", "generated"] = Field(description="'train' (an input photo) or 'generated'.")
    name: str = Field(description="Image file name.")
    width: int = Field(description="Image width, pixels.")
    height: int = Field(description="Image height, pixels.")
    K: list[list[float]] = Field(description="3x3 pinhole intrinsics, pixels (OpenCV convention).")
    world_to_camera: list[list[float]] = Field(
        description="4x4 world-to-camera extrinsics, OpenCV camera axes (x right, y down, z forward), scene world frame."
    )
    image_url: str | None = Field(description="The view's image; null when it is not stored.")


class HeldOutViewPublic(BaseModel):
    """A test view: the render of the trained scene beside the held-out photo."""

    name: str = Field(description="The view's image stem.")
    render_url: str = Field(description="The render of the trained scene from the view's camera.")
    photo_url: str | None = Field(description="The held-out photo; null when it is not stored.")


class ImagePublic(BaseModel):
    name: str = Field(description="File name.")
    url: str = Field(description="Download path.")


class JobViewsPublic(BaseModel):
    """The cameras, photos and renders of a job; lists fill in as the stages write them."""

    cameras: list[CameraViewPublic] = Field(description="Training views, then generated ones (after export).")
    test: list[HeldOutViewPublic] = Field(description="Test views with renders (scenes with a split).")
    renders: list[ImagePublic] = Field(description="Other renders, such as the mesh preview.")


class LoopViewPublic(BaseModel):
    """One generated view of a loop and its pictures."""

    name: str = Field(description="The generated view's name.")
    pictures: dict[str, str] = Field(
        description="Picture URL by kind: 'render' (the scene as trained), 'mask' (what was unseen), "
        "'completed' (the inpainter's answer), 'image' (what training took)."
    )


class LoopReportPublic(BaseModel):
    """One generative loop: its stage's figures and its pictures."""

    loop: int = Field(description="Loop number, from 1.")
    status: str | None = Field(description="The loop stage's status; null before it is recorded.")
    seconds: float | None = Field(description="Wall time of the loop stage, seconds.")
    summary: dict[str, Any] = Field(description="The loop stage's summary from the job manifest.")
    views: list[LoopViewPublic] = Field(description="The generated views of the loop.")


class JobLoopsPublic(BaseModel):
    """The generative loops' report of a job."""

    data: list[LoopReportPublic] = Field(description="The loops, in order; empty for methods without one.")
    report_url: str | None = Field(description="The job's report.html, when published.")


def inline_json_schema(model: type[BaseModel]) -> dict[str, object]:
    """`model`'s JSON schema with its `$defs` written in place, for a schema outside components.

    A schema placed by hand in a response's `content` keeps pydantic's `#/$defs/...` references,
    which nothing in the OpenAPI document resolves.
    """
    schema = model.model_json_schema()
    defs = schema.pop("$defs", {})

    def resolve(node: object) -> object:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                siblings = {k: v for k, v in node.items() if k != "$ref"}
                return resolve({**defs[ref.removeprefix("#/$defs/")], **siblings})
            return {key: resolve(value) for key, value in node.items()}
        if isinstance(node, list):
            return [resolve(item) for item in node]
        return node

    return resolve(schema)


def sse_event_schema(model: type[BaseModel]) -> dict[str, object]:
    """The schema of one server-sent event whose `data:` line is `model` as JSON."""
    return {
        "type": "object",
        "required": ["event", "data"],
        "properties": {
            "event": {"type": "string", "description": "The event's type (the `type` field of its data)."},
            "id": {"type": "string", "description": "Stream position; send it as Last-Event-ID to resume after it."},
            "data": {
                "type": "string",
                "contentMediaType": "application/json",
                "contentSchema": inline_json_schema(model),
                "description": f"A {model.__name__} as JSON.",
            },
        },
    }


def error_responses(*statuses: int) -> dict[int | str, dict[str, object]]:
    """OpenAPI `responses` entries documenting the error body for `statuses`."""
    return {status: {"model": ErrorPublic} for status in statuses}
