"""The server-sent-events stream of one job: Redis stream first, the job record as fallback.

Every stream starts with a `status` snapshot taken from the record and ends when the job is
final (or deleted). Redis events carry their stream ids as SSE ids, so a client reconnecting
with `Last-Event-ID` resumes where it stopped. The record is re-read every `poll_s` even while
Redis answers, so a job whose final event was lost still ends its stream; when Redis fails,
the stream follows the record alone and sends a snapshot whenever it changes.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import redis
from g4splat_shared.artifact_store import JobStore
from g4splat_shared.events import STREAM_START, JobEvent, JobEventType, read_events
from g4splat_shared.jobs import JobRecord

_STREAM_ID = re.compile(r"^\d+-\d+$")


@dataclass(frozen=True)
class StreamTiming:
    """How the stream waits: Redis read block (ms), record re-read interval and keep-alive (s)."""

    block_ms: int
    poll_s: float
    keepalive_s: float


def format_sse(event: JobEvent, event_id: str | None = None) -> str:
    """One event in the `text/event-stream` wire format."""
    head = f"id: {event_id}\n" if event_id else ""
    return f"{head}event: {event.type.value}\ndata: {event.model_dump_json()}\n\n"


def snapshot(record: JobRecord) -> JobEvent:
    """A `status` event describing the record as it is now."""
    message = record.error.message if record.error else ""
    return JobEvent(
        type=JobEventType.STATUS, stage=record.stage, progress=record.progress, status=record.status, message=message
    )


def _state(record: JobRecord) -> tuple[object, ...]:
    return (record.status, record.stage, record.progress, record.cancel_requested)


def job_event_stream(
    store: JobStore,
    client: redis.Redis,
    job_id: str,
    timing: StreamTiming,
    last_event_id: str | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> Iterator[str]:
    """Yield SSE chunks for `job_id` until the job is final or gone."""
    record = store.get(job_id)
    if record is None:
        return
    yield format_sse(snapshot(record))
    if record.status.is_terminal:
        return
    last_id = last_event_id if last_event_id and _STREAM_ID.match(last_event_id) else STREAM_START
    use_redis = True
    seen = _state(record)
    next_check = clock() + timing.poll_s
    last_write = clock()
    while True:
        if use_redis:
            try:
                items = read_events(client, job_id, last_id, block_ms=timing.block_ms)
            except redis.RedisError:
                use_redis = False
                items = []
                yield ": events unavailable; following the job record\n\n"
            for item in items:
                last_id = item.id
                last_write = clock()
                yield format_sse(item.event, item.id)
                if item.event.type is JobEventType.STATUS and item.event.status and item.event.status.is_terminal:
                    return
        else:
            sleep(timing.poll_s)
        if not use_redis or clock() >= next_check:
            next_check = clock() + timing.poll_s
            record = store.get(job_id)
            if record is None:
                return
            if record.status.is_terminal:
                yield format_sse(snapshot(record))
                return
            if not use_redis and _state(record) != seen:
                seen = _state(record)
                last_write = clock()
                yield format_sse(snapshot(record))
        if clock() - last_write >= timing.keepalive_s:
            last_write = clock()
            yield ": keep-alive\n\n"
