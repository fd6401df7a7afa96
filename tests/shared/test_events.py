"""Job events over a real Redis stream."""

from __future__ import annotations

import threading
import time

import pytest

redis = pytest.importorskip("redis")

from g4splat_shared.events import (  # noqa: E402
    STREAM_START,
    JobEvent,
    JobEventType,
    publish_event,
    read_events,
    stream_key,
)
from g4splat_shared.jobs import JobStatus, new_job_id  # noqa: E402


@pytest.fixture(params=[False, True], ids=["bytes", "decoded"])
def client(request, redis_url: str):
    return redis.Redis.from_url(redis_url, decode_responses=request.param)


def test_events_come_back_in_order_with_ids(client):
    job = new_job_id()
    sent = [
        JobEvent(type=JobEventType.STATUS, status=JobStatus.RUNNING),
        JobEvent(type=JobEventType.STAGE_STARTED, stage="ingest", progress=0.0),
        JobEvent(type=JobEventType.STAGE_PROGRESS, stage="ingest", progress=0.4, message="half"),
    ]
    ids = [publish_event(client, job, e) for e in sent]
    got = read_events(client, job)
    assert [g.event for g in got] == sent
    assert [g.id for g in got] == ids
    assert read_events(client, job, last_id=ids[0]) == got[1:]
    assert read_events(client, job, last_id=ids[-1]) == []


def test_streams_are_per_job_and_expire(client):
    a, b = new_job_id(), new_job_id()
    publish_event(client, a, JobEvent(type=JobEventType.STATUS, status=JobStatus.QUEUED), ttl_s=100)
    assert read_events(client, b) == []
    assert 0 < client.ttl(stream_key(a)) <= 100


def test_streams_are_trimmed(client):
    job = new_job_id()
    for i in range(300):
        publish_event(client, job, JobEvent(type=JobEventType.STAGE_PROGRESS, stage="t", progress=i / 300), maxlen=10)
    # Approximate trimming keeps at least `maxlen` and far fewer than all.
    assert 10 <= client.xlen(stream_key(job)) < 300


def test_blocking_read_wakes_on_a_new_event(client):
    job = new_job_id()
    event = JobEvent(type=JobEventType.STATUS, status=JobStatus.SUCCEEDED)

    def later() -> None:
        time.sleep(0.2)
        publish_event(client, job, event)

    thread = threading.Thread(target=later)
    thread.start()
    got = read_events(client, job, STREAM_START, block_ms=5000)
    thread.join()
    assert [g.event for g in got] == [event]


def test_unreachable_redis_raises_a_redis_error(dead_redis_url: str):
    client = redis.Redis.from_url(dead_redis_url, socket_connect_timeout=0.5)
    with pytest.raises(redis.exceptions.RedisError):
        read_events(client, new_job_id())
