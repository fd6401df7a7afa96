"""`/v1/jobs`: submit, list, read, cancel and delete jobs."""

from __future__ import annotations

import json
import logging
import shutil
from typing import Annotated

from fastapi import APIRouter, File, Header, Query, Response, UploadFile
from fastapi.concurrency import run_in_threadpool
from g4splat_shared.artifact_store import ARTIFACT_ARCHIVES, JobNotFound, JobStore
from g4splat_shared.events import JobEvent, JobEventType
from g4splat_shared.jobs import JobRecord, JobStatus, job_id_for, new_job_id
from pydantic import ValidationError

from g4splat.api.deps import (
    CallerDep,
    OwnedJobDep,
    RedisDep,
    SettingsDep,
    StoreDep,
    enqueue_job,
    publish_quietly,
)
from g4splat.api.errors import ApiError
from g4splat.api.schemas import MAX_PAGE, JobCreate, JobForm, JobPublic, JobsPublic, error_responses
from g4splat.api.uploads import stage_upload
from g4splat.core.settings import Settings

log = logging.getLogger(__name__)

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

def to_public(store: JobStore, record: JobRecord) -> JobPublic:
    out_dir = store.out_dir(record.id)
    archives = [name for name, folder in ARTIFACT_ARCHIVES.items() if (out_dir / folder).is_dir()]
    return JobPublic.from_record(record, archives)


def _job_options(form: JobForm) -> JobCreate:
    fields, options = form.fields(), form.options
    if options is None:
        return fields
    if fields.model_fields_set:
        raise ApiError(422, "conflicting_options", "send the options as form fields or as one JSON 'options' field, not both")
    try:
        doc = json.loads(options)
    except json.JSONDecodeError as exc:
        raise ApiError(422, "invalid_options", f"'options' is not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ApiError(422, "invalid_options", "'options' must be a JSON object")
    unknown = sorted(set(doc) - set(JobCreate.model_fields))
    if unknown:
        raise ApiError(422, "unknown_field", f"unknown option(s): {', '.join(unknown)}")
    try:
        return JobCreate.model_validate(doc)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()[:5])
        raise ApiError(422, "invalid_options", problems) from None


def _submit(
    settings: Settings,
    store: JobStore,
    owner: str,
    options: JobCreate,
    files: list[UploadFile],
    idempotency_key: str | None,
) -> tuple[JobRecord, bool]:
    """Validate the upload and publish the job; (record, created). Leaves nothing when refused."""
    staging = store.new_staging()
    try:
        job_input = stage_upload(files, staging, settings.upload_limits())
        if job_input.images == 1 and not job_input.posed:
            _require_single_view_inpainter(options)
        record = JobRecord(
            id=job_id_for(owner, idempotency_key) if idempotency_key else new_job_id(),
            owner=owner,
            method=options.method or settings.default_method,
            preset=options.preset or settings.default_preset,
            seed=options.seed,
            views=options.views,
            inpainter=options.inpainter,
            input=job_input,
            idempotency_key=idempotency_key,
        )
        result = store.create(record, staging)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if result.created:
        try:
            enqueue_job(settings, record.id)
        except Exception as exc:
            # The record is written and queued: the reconciler enqueues it once the broker is back.
            log.warning("job %s recorded but not enqueued: %s", record.id, exc)
    return result.record, result.created


def _require_single_view_inpainter(options: JobCreate) -> None:
    """A one-photo job needs a backend that generates the views around it (422 otherwise)."""
    from g4splat.core.errors import UserError
    from g4splat.ingest.single_view.generate import require_single_view_backend
    from g4splat.job.context import DEFAULT_INPAINTER

    try:
        require_single_view_backend(options.inpainter or DEFAULT_INPAINTER)
    except UserError as exc:
        raise ApiError(422, exc.code, exc.message) from None


@router.post(
    "",
    status_code=201,
    response_model=JobPublic,
    operation_id="create_job",
    summary="Submit a reconstruction job",
    responses={
        200: {"model": JobPublic, "description": "A retry with the same Idempotency-Key: the job it created."},
        **error_responses(400, 401, 413, 415, 422),
    },
)
async def create_job(
    response: Response,
    caller: CallerDep,
    settings: SettingsDep,
    store: StoreDep,
    redis_client: RedisDep,
    form: Annotated[JobForm, File(media_type="multipart/form-data")],
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            min_length=1,
            max_length=200,
            description="Retrying a submission with the same key returns the job the first one created.",
        ),
    ] = None,
) -> JobPublic:
    """Upload photos, a scene zip or a video and queue their reconstruction.

    Every file is typed by its content and decoded before the job is accepted; a refused
    upload leaves nothing behind. The response's `Location` header is the job's URL.
    """
    job_options = _job_options(form)
    if idempotency_key is not None:
        existing = await run_in_threadpool(store.find_idempotent, caller.owner, idempotency_key)
        if existing is not None:
            response.status_code = 200
            response.headers["Location"] = f"/v1/jobs/{existing.id}"
            return to_public(store, existing)
    record, created = await run_in_threadpool(
        _submit, settings, store, caller.owner, job_options, form.files, idempotency_key
    )
    if created:
        event = JobEvent(type=JobEventType.STATUS, status=record.status, message="job accepted")
        await run_in_threadpool(publish_quietly, redis_client, record.id, event)
    else:
        response.status_code = 200
    response.headers["Location"] = f"/v1/jobs/{record.id}"
    return to_public(store, record)


@router.get("", response_model=JobsPublic, operation_id="list_jobs", summary="List your jobs", responses=error_responses(401))
def list_jobs(
    caller: CallerDep,
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE, description="Page size.")] = 20,
    offset: Annotated[int, Query(ge=0, description="How many of the newest jobs to skip.")] = 0,
) -> JobsPublic:
    """The caller's jobs, newest first."""
    page = store.list(caller.owner, limit=limit, offset=offset)
    next_offset = offset + len(page.records)
    return JobsPublic(
        data=[to_public(store, r) for r in page.records],
        count=page.total,
        limit=limit,
        offset=offset,
        next_offset=next_offset if next_offset < page.total else None,
    )


@router.get(
    "/{job_id}", response_model=JobPublic, operation_id="get_job", summary="Read a job", responses=error_responses(401, 404)
)
def get_job(job: OwnedJobDep, store: StoreDep) -> JobPublic:
    """Status, current stage, progress, per-stage timings, error and artifacts of a job."""
    return to_public(store, job)


def _request_cancel(record: JobRecord) -> JobRecord:
    if record.status.is_terminal:
        return record
    if record.status is JobStatus.QUEUED:
        # Nobody runs it: a worker that picks it up later finds it final and skips it.
        return record.evolve(status=JobStatus.CANCELED, cancel_requested=True, lease=None)
    if record.cancel_requested:
        return record
    return record.evolve(cancel_requested=True)


@router.post(
    "/{job_id}/cancel",
    response_model=JobPublic,
    operation_id="cancel_job",
    summary="Cancel a job",
    responses=error_responses(401, 404),
)
def cancel_job(job: OwnedJobDep, store: StoreDep, redis_client: RedisDep) -> JobPublic:
    """A queued job is canceled at once; a running one stops at its worker's next check."""
    try:
        record = store.update(job.id, _request_cancel)
    except JobNotFound:
        raise ApiError(404, "job_not_found", f"no job {job.id}") from None
    if record.status is JobStatus.CANCELED and job.status is not JobStatus.CANCELED:
        publish_quietly(redis_client, record.id, JobEvent(type=JobEventType.STATUS, status=record.status))
    return to_public(store, record)


@router.delete(
    "/{job_id}",
    status_code=204,
    response_class=Response,
    response_model=None,
    operation_id="delete_job",
    summary="Delete a job and its files",
    responses=error_responses(401, 404),
)
def delete_job(job: OwnedJobDep, store: StoreDep) -> Response:
    """Removes the job's record, input and artifacts; a running job is canceled first."""
    try:
        store.update(job.id, _request_cancel)
    except JobNotFound:
        raise ApiError(404, "job_not_found", f"no job {job.id}") from None
    store.delete(job.id)
    return Response(status_code=204)
