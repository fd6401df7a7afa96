"""Listing, reading, canceling and deleting jobs; authentication and tenancy."""

from __future__ import annotations

import redis
from api_helpers import ALICE_KEY, BOB_KEY, auth, files_field, image_bytes
from fastapi.testclient import TestClient
from g4splat_shared.artifact_store import JobStore
from g4splat_shared.enums import StageStatus
from g4splat_shared.events import read_events
from g4splat_shared.jobs import JobError, JobStatus, StageTiming
from g4splat_shared.leases import acquire_lease


def submit(client: TestClient, headers: dict[str, str] | None = None, seed: int = 0) -> dict:
    resp = client.post("/v1/jobs", files=files_field(("a.png", image_bytes(seed=seed)), ("b.png", image_bytes(seed=seed + 100))), data={"seed": str(seed)}, headers=headers or {})
    assert resp.status_code == 201, resp.text
    return resp.json()


def test_list_is_newest_first_and_paginated(client: TestClient):
    ids = [submit(client, seed=i)["id"] for i in range(5)]
    newest_first = list(reversed(ids))
    seen, offset, pages = [], 0, 0
    while offset is not None:
        page = client.get("/v1/jobs", params={"limit": 2, "offset": offset}).json()
        assert page["count"] == 5 and page["limit"] == 2 and page["offset"] == offset
        assert len(page["data"]) <= 2
        seen += [job["id"] for job in page["data"]]
        offset = page["next_offset"]
        pages += 1
    assert seen == newest_first and pages == 3
    assert client.get("/v1/jobs", params={"offset": 10}).json()["data"] == []


def test_get_job_shows_progress_stages_error_and_artifacts(client: TestClient, store: JobStore):
    job = submit(client)
    out = store.out_dir(job["id"])
    (out / "cameras").mkdir(parents=True)
    (out / "cameras" / "transforms.json").write_text("{}")
    store.update(
        job["id"],
        lambda r: r.evolve(
            status=JobStatus.FAILED,
            stage="train",
            progress=0.4,
            stages=[StageTiming(name="ingest", status=StageStatus.DONE, seconds=1.5), StageTiming(name="train", status=StageStatus.FAILED)],
            error=JobError(code="bad_input", message="no poses"),
        ),
    )
    got = client.get(f"/v1/jobs/{job['id']}").json()
    assert got["status"] == "failed" and got["stage"] == "train" and got["progress"] == 0.4
    assert [s["name"] for s in got["stages"]] == ["ingest", "train"] and got["stages"][0]["seconds"] == 1.5
    assert got["error"] == {"code": "bad_input", "message": "no poses"}
    assert got["artifacts"] == [
        {"name": "cameras.zip", "size": None, "sha256": None, "url": f"/v1/jobs/{job['id']}/artifacts/cameras.zip"}
    ]


def test_unknown_and_malformed_ids_are_404(client: TestClient):
    for job_id in ("0" * 32, "not-a-job", "..%2F..%2Fetc"):
        resp = client.get(f"/v1/jobs/{job_id}")
        assert resp.status_code == 404 and resp.json()["error"]["code"] in ("job_not_found", "not_found")


def test_cancel_of_a_queued_job_is_immediate(client: TestClient, store: JobStore, settings):
    job = submit(client)
    resp = client.post(f"/v1/jobs/{job['id']}/cancel")
    assert resp.status_code == 200
    assert resp.json()["status"] == "canceled" and resp.json()["cancel_requested"] is True
    assert store.require(job["id"]).status is JobStatus.CANCELED
    assert acquire_lease(store, job["id"], "late-worker", ttl_s=10) is None
    events = read_events(redis.Redis.from_url(settings.redis_url), job["id"])
    assert events[-1].event.status is JobStatus.CANCELED
    again = client.post(f"/v1/jobs/{job['id']}/cancel")
    assert again.status_code == 200 and again.json()["status"] == "canceled"


def test_cancel_of_a_running_job_asks_the_worker(client: TestClient, store: JobStore):
    job = submit(client)
    assert acquire_lease(store, job["id"], "w1", ttl_s=60) == 1
    resp = client.post(f"/v1/jobs/{job['id']}/cancel")
    assert resp.json()["status"] == "running" and resp.json()["cancel_requested"] is True
    record = store.require(job["id"])
    assert record.cancel_requested and record.lease.holder == "w1"


def test_cancel_of_a_finished_job_changes_nothing(client: TestClient, store: JobStore):
    job = submit(client)
    store.update(job["id"], lambda r: r.evolve(status=JobStatus.SUCCEEDED, progress=1.0))
    resp = client.post(f"/v1/jobs/{job['id']}/cancel")
    assert resp.json()["status"] == "succeeded" and resp.json()["cancel_requested"] is False


def test_delete_removes_record_and_files(client: TestClient, store: JobStore):
    queued = submit(client, seed=1)
    running = submit(client, seed=2)
    acquire_lease(store, running["id"], "w1", ttl_s=60)
    (store.out_dir(running["id"])).mkdir()
    (store.out_dir(running["id"]) / "mesh.ply").write_bytes(b"ply")
    for job in (queued, running):
        resp = client.delete(f"/v1/jobs/{job['id']}")
        assert resp.status_code == 204 and resp.content == b""
        assert client.get(f"/v1/jobs/{job['id']}").status_code == 404
        assert not store.job_dir(job["id"]).exists()
    assert client.get("/v1/jobs").json()["count"] == 0
    assert client.delete(f"/v1/jobs/{queued['id']}").status_code == 404


def test_requests_need_a_valid_key_when_keys_are_configured(keyed_client: TestClient, store: JobStore):
    missing = keyed_client.get("/v1/jobs")
    assert missing.status_code == 401 and missing.json()["error"]["code"] == "missing_api_key"
    assert missing.headers["WWW-Authenticate"] == "Bearer"
    wrong = keyed_client.get("/v1/jobs", headers=auth("not-a-key"))
    assert wrong.status_code == 401 and wrong.json()["error"]["code"] == "invalid_api_key"
    upload = keyed_client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))))
    assert upload.status_code == 401
    assert list(store.jobs_dir.iterdir()) == [] and list(store.staging_dir.iterdir()) == []
    assert keyed_client.get("/v1/jobs", headers=auth(ALICE_KEY)).status_code == 200


def test_other_owners_jobs_do_not_exist(keyed_client: TestClient, store: JobStore):
    job = submit(keyed_client, headers=auth(ALICE_KEY))
    assert store.require(job["id"]).owner == "alice"
    bob = auth(BOB_KEY)
    for method, path in (
        ("GET", f"/v1/jobs/{job['id']}"),
        ("POST", f"/v1/jobs/{job['id']}/cancel"),
        ("DELETE", f"/v1/jobs/{job['id']}"),
        ("GET", f"/v1/jobs/{job['id']}/events"),
        ("GET", f"/v1/jobs/{job['id']}/artifacts/mesh.glb"),
    ):
        resp = keyed_client.request(method, path, headers=bob)
        assert resp.status_code == 404, (method, path)
        assert resp.json()["error"]["code"] == "job_not_found"
    assert keyed_client.get("/v1/jobs", headers=bob).json()["count"] == 0
    assert store.require(job["id"]).status is JobStatus.QUEUED
    assert keyed_client.get(f"/v1/jobs/{job['id']}", headers=auth(ALICE_KEY)).status_code == 200


def test_without_keys_only_loopback_callers_are_served(settings, enqueued):
    from g4splat.api.app import create_app

    with TestClient(create_app(settings), client=("198.51.100.2", 40000)) as remote:
        resp = remote.get("/v1/jobs")
    assert resp.status_code == 401 and resp.json()["error"]["code"] == "unauthorized"


def test_health_needs_no_key(keyed_client: TestClient):
    assert keyed_client.get("/healthz").json() == {"status": "ok"}
    assert keyed_client.get("/readyz").status_code == 200
