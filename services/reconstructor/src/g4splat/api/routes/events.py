"""`/v1/jobs/{id}/events`: live progress as server-sent events."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header
from fastapi.responses import StreamingResponse
from g4splat_shared.events import JobEvent

from g4splat.api.deps import OwnedJobDep, RedisDep, SettingsDep, StoreDep
from g4splat.api.event_stream import StreamTiming, job_event_stream
from g4splat.api.schemas import error_responses, sse_event_schema

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])


@router.get(
    "/{job_id}/events",
    response_class=StreamingResponse,
    response_model=None,
    operation_id="stream_job_events",
    summary="Follow a job's progress",
    responses={
        200: {
            "description": "`text/event-stream`: each event's `event:` is its type, `data:` a JobEvent as JSON.",
            "content": {"text/event-stream": {"schema": sse_event_schema(JobEvent)}},
        },
        **error_responses(401, 404),
    },
)
def stream_job_events(
    job: OwnedJobDep,
    settings: SettingsDep,
    store: StoreDep,
    redis_client: RedisDep,
    last_event_id: Annotated[
        str | None, Header(alias="Last-Event-ID", description="Resume after this event id.")
    ] = None,
) -> StreamingResponse:
    """Stage changes and progress until the job is final; starts with a status snapshot."""
    timing = StreamTiming(
        block_ms=settings.events_block_ms, poll_s=settings.events_poll_s, keepalive_s=settings.events_keepalive_s
    )
    stream = job_event_stream(store, redis_client, job.id, timing, last_event_id)
    return StreamingResponse(
        stream,
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )
