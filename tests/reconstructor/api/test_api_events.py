"""GET /v1/jobs/{id}/events (server-sent events) and /readyz, with Redis up and down."""

from __future__ import annotations

import json
import threading
import time

import redis
from api_helpers import LOOPBACK_CLIENT, files_field, image_bytes
from fastapi.testclient import TestClient
from g4splat_shared.artifact_store import JobStore
from g4splat_shared.events import JobEvent, JobEventType, publish_event
from g4splat_shared.jobs import JobStatus
from g4splat_shared.leases import acquire_lease

from g4splat.api.app import create_app


def parse_sse(text: str) -> list[dict]:
    """[{'id': ..., 'event': ..., 'data': {...}}] for each event; comment lines dropped."""
    events = []
    for block in text.strip().split("\n\n"):
        fields = {}
        for line in block.splitlines():
            if line.startswith(":"):
                continue
            key, _, value = line.partition(": ")
            fields[key] = value
        if "data" in fields:
            fields["data"] = json.loads(fields["data"])
            events.append(fields)
    return events


def submit(client: TestClient) -> str:
    return client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1)))).json()["id"]


def test_stream_relays_redis_events_until_the_job_is_final(client: TestClient, settings, store: JobStore):
    job_id = submit(client)
    r = redis.Redis.from_url(settings.redis_url)
    acquire_lease(store, job_id, "w1", ttl_s=60)

    def worker() -> None:
        for event in (
            JobEvent(type=JobEventType.STAGE_STARTED, stage="ingest", progress=0.0),
            JobEvent(type=JobEventType.STAGE_PROGRESS, stage="ingest", progress=0.5, message="half"),
            JobEvent(type=JobEventType.STAGE_FINISHED, stage="ingest", progress=1.0),
        ):
            time.sleep(0.05)
            publish_event(r, job_id, event)
        store.update(job_id, lambda rec: rec.evolve(status=JobStatus.SUCCEEDED, progress=1.0))
        publish_event(r, job_id, JobEvent(type=JobEventType.STATUS, status=JobStatus.SUCCEEDED, progress=1.0))

    thread = threading.Thread(target=worker)
    thread.start()
    resp = client.get(f"/v1/jobs/{job_id}/events")
    thread.join()
    assert resp.status_code == 200 and resp.headers["Content-Type"].startswith("text/event-stream")
    events = parse_sse(resp.text)
    assert events[0]["event"] == "status" and "id" not in events[0]
    assert [e["event"] for e in events[1:]] == ["status", "stage_started", "stage_progress", "stage_finished", "status"]
    assert events[1]["data"]["status"] == "queued"
    assert events[3]["data"]["progress"] == 0.5 and events[3]["data"]["message"] == "half"
    assert events[-1]["data"]["status"] == "succeeded"
    assert all(e.get("id") for e in events[1:])

    resumed = parse_sse(client.get(f"/v1/jobs/{job_id}/events", headers={"Last-Event-ID": events[2]["id"]}).text)
    assert len(resumed) == 1 and resumed[0]["data"]["status"] == "succeeded"


def test_stream_of_a_final_job_is_one_snapshot(client: TestClient, store: JobStore):
    job_id = submit(client)
    client.post(f"/v1/jobs/{job_id}/cancel")
    events = parse_sse(client.get(f"/v1/jobs/{job_id}/events").text)
    assert len(events) == 1 and events[0]["data"]["status"] == "canceled"


def test_stream_ends_from_the_record_when_the_final_event_is_lost(client: TestClient, store: JobStore):
    job_id = submit(client)
    acquire_lease(store, job_id, "w1", ttl_s=60)

    def finish() -> None:
        time.sleep(0.3)
        store.update(job_id, lambda rec: rec.evolve(status=JobStatus.FAILED, progress=0.3))

    thread = threading.Thread(target=finish)
    thread.start()
    events = parse_sse(client.get(f"/v1/jobs/{job_id}/events").text)
    thread.join()
    assert events[-1]["event"] == "status" and events[-1]["data"]["status"] == "failed"


def test_stream_follows_the_record_when_redis_is_down(make_settings, dead_redis_url, enqueued):
    settings = make_settings(redis_url=dead_redis_url, redis_timeout_s=0.2)
    store = JobStore(settings.artifact_root)
    with TestClient(create_app(settings), client=LOOPBACK_CLIENT) as client:
        job_id = submit(client)
        acquire_lease(store, job_id, "w1", ttl_s=60)

        def progress() -> None:
            time.sleep(0.3)
            store.update(job_id, lambda rec: rec.evolve(stage="train", progress=0.6))
            time.sleep(0.3)
            store.update(job_id, lambda rec: rec.evolve(status=JobStatus.SUCCEEDED, progress=1.0))

        thread = threading.Thread(target=progress)
        thread.start()
        resp = client.get(f"/v1/jobs/{job_id}/events")
        thread.join()
    assert resp.status_code == 200
    events = parse_sse(resp.text)
    assert events[0]["data"]["status"] == "running"
    assert any(e["data"]["stage"] == "train" and e["data"]["progress"] == 0.6 for e in events)
    assert events[-1]["data"]["status"] == "succeeded"
    assert "events unavailable" in resp.text


def test_readyz_reports_redis_down(make_settings, dead_redis_url, enqueued):
    settings = make_settings(redis_url=dead_redis_url, redis_timeout_s=0.2)
    with TestClient(create_app(settings), client=LOOPBACK_CLIENT) as client:
        resp = client.get("/readyz")
        assert client.get("/healthz").status_code == 200
        upload = client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))))
    assert resp.status_code == 503
    assert resp.json() == {"status": "unavailable", "redis": False, "artifact_store": True}
    # Jobs are still accepted: the record is the truth and events are best effort.
    assert upload.status_code == 201


def test_readyz_when_everything_answers(client: TestClient):
    resp = client.get("/readyz")
    assert resp.status_code == 200
    assert resp.json() == {"status": "ready", "redis": True, "artifact_store": True}
