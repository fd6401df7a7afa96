"""Live job progress over a Redis stream per job, `g4splat:events:<job_id>`.

Workers publish; the API's server-sent-events route reads. Redis is disposable: a reader that
finds no stream (or no Redis) falls back to the job record, which stays the source of truth.
The Redis client is passed in (any redis-py `Redis`, with or without `decode_responses`), so
this module imports nothing beyond pydantic.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from enum import Enum
from typing import Any, Protocol

from g4splat_shared.jobs import JobStatus, utc_now
from pydantic import BaseModel, ConfigDict, Field

STREAM_PREFIX = "g4splat:events:"
# A stream keeps about this many entries (older ones are trimmed) ...
STREAM_MAXLEN = 1000
# ... and disappears this long after its last event.
STREAM_TTL_S = 7 * 24 * 3600
# A stream id before every real one: reading after it replays the whole stream.
STREAM_START = "0-0"


class RedisStreams(Protocol):
    """The part of redis-py's client this module uses."""

    def xadd(self, name: str, fields: dict[str, str], maxlen: int | None = ..., approximate: bool = ...) -> Any: ...

    def xread(self, streams: dict[str, str], count: int | None = ..., block: int | None = ...) -> Any: ...

    def expire(self, name: str, time: int) -> Any: ...


class JobEventType(str, Enum):
    """What an event reports."""

    STAGE_STARTED = "stage_started"
    STAGE_PROGRESS = "stage_progress"
    STAGE_FINISHED = "stage_finished"
    STATUS = "status"


class JobEvent(BaseModel):
    """One change of a job, as clients see it on the events stream."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    type: JobEventType = Field(description="What the event reports.")
    stage: str | None = Field(None, description="The stage it concerns (stage_* events).")
    progress: float | None = Field(None, ge=0.0, le=1.0, description="Overall job progress, 0..1, when known.")
    status: JobStatus | None = Field(None, description="The job's status (always set on 'status' events).")
    message: str = Field("", description="A human-readable note.")
    ts: datetime = Field(default_factory=utc_now, description="UTC time the event was published.")


@dataclass(frozen=True)
class StreamedEvent:
    """An event with its Redis stream id (use it as `last_id` to read what came after)."""

    id: str
    event: JobEvent


def stream_key(job_id: str) -> str:
    return f"{STREAM_PREFIX}{job_id}"


def publish_event(
    redis: RedisStreams, job_id: str, event: JobEvent, *, maxlen: int = STREAM_MAXLEN, ttl_s: int = STREAM_TTL_S
) -> str:
    """Append `event` to the job's stream; returns its stream id.

    Args:
        redis: a redis-py client.
        job_id: the job.
        event: what happened.
        maxlen: the stream is trimmed to about this many entries.
        ttl_s: the stream expires this many seconds after its latest event.
    Raises:
        redis.exceptions.RedisError: Redis is unreachable (callers treat events as best effort).
    """
    key = stream_key(job_id)
    entry_id = redis.xadd(key, {"event": event.model_dump_json()}, maxlen=maxlen, approximate=True)
    redis.expire(key, ttl_s)
    return _text(entry_id)


def read_events(
    redis: RedisStreams, job_id: str, last_id: str = STREAM_START, block_ms: int | None = None, count: int = 100
) -> list[StreamedEvent]:
    """Events after `last_id`, oldest first (at most `count`).

    Args:
        redis: a redis-py client.
        job_id: the job.
        last_id: a stream id from an earlier read, or `STREAM_START` for the whole stream.
        block_ms: wait up to this many milliseconds for an event when there is none yet;
            None returns at once.
        count: the most events returned by one call.
    Returns:
        The events, empty when none came (or the stream does not exist).
    Raises:
        redis.exceptions.RedisError: Redis is unreachable.
    """
    reply = redis.xread({stream_key(job_id): last_id}, count=count, block=block_ms)
    events = []
    for _stream, entries in _stream_entries(reply):
        for entry_id, fields in entries:
            payload = fields.get("event", fields.get(b"event"))
            events.append(StreamedEvent(id=_text(entry_id), event=JobEvent.model_validate_json(payload)))
    return events


def _stream_entries(reply: Any) -> list[tuple[Any, list[tuple[Any, dict[Any, Any]]]]]:
    # redis-py answers XREAD with a list of [stream, entries] pairs under RESP2 and with a
    # {stream: [entries]} mapping under RESP3.
    if not reply:
        return []
    if isinstance(reply, dict):
        return [(name, _unwrap(entries)) for name, entries in reply.items()]
    return [(name, entries) for name, entries in reply]


def _unwrap(entries: list[Any]) -> list[Any]:
    # Under RESP3 the entries arrive wrapped in one more list.
    return entries[0] if entries and isinstance(entries[0], list) else entries


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)
