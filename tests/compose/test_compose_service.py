"""docker-compose.yml on a real engine, over HTTP only, as a user would use it.

Uploads of each kind, polling, the SSE stream, downloads, owner isolation, a SIGKILLed worker
container, Redis restarted without its data, two reconstruct workers sharing ten jobs, and
schemathesis against the containers' API. The tests run in this order on one project.
"""

from __future__ import annotations

import hashlib
import time

import httpx
import pytest
from harness import TEST_KEYS as KEYS

from integration.api_fuzz import assert_clean, run_schemathesis
from integration.mesh_files import glb_counts, ply_counts
from integration.service_client import (
    EventFollower,
    assert_artifacts_published_once,
    assert_each_stage_completed_once,
    get_job,
    mid_job,
    submit,
    wait_final,
    wait_until,
)

pytestmark = [pytest.mark.compose, pytest.mark.timeout(3600)]

ALICE = {"Authorization": f"Bearer {KEYS['alice']}"}
BOB = {"Authorization": f"Bearer {KEYS['bob']}"}
# Jobs of the test preset take seconds alone; on a shared two-core machine, minutes.
JOB_TIMEOUT_S = 900


def _succeeded(project, job_id: str, headers=ALICE) -> dict:
    job = wait_final(project.api_url, job_id, JOB_TIMEOUT_S, headers=headers)
    assert job["status"] == "succeeded", job
    return job


def test_a_zip_photos_and_a_video_become_meshes_and_splats(project, uploads):
    api = project.api_url
    zipped = submit(api, uploads.scene_zip, headers=ALICE)
    follower = EventFollower(api, zipped["id"], headers=ALICE)
    photos = submit(api, *uploads.photos, headers=ALICE)
    video = submit(api, uploads.video, headers=ALICE)
    assert (zipped["input"]["posed"], photos["input"]["posed"]) == (True, False)
    assert photos["input"]["images"] == len(uploads.photos) and video["input"]["kind"] == "video"

    for submitted in (zipped, photos, video):
        job = _succeeded(project, submitted["id"])
        assert job["progress"] == 1.0 and job["attempts"] == 1
        glb = download_checked(api, job, "mesh.glb")
        mesh = glb_counts(glb)
        assert mesh.vertices > 0 and mesh.faces > 0
        splats = ply_counts(download_checked(api, job, "splats.ply"))
        assert splats.vertices > 0

    follower.join()
    stages = [timing["name"] for timing in get_job(api, zipped["id"], ALICE)["stages"]]
    assert follower.stage_sequence() == [(kind, name) for name in stages for kind in ("stage_started", "stage_finished")]
    statuses = [data["status"] for kind, data in follower.events if kind == "status"]
    assert "running" in statuses and statuses[-1] == "succeeded"


def download_checked(api: str, job: dict, name: str) -> bytes:
    listed = next(a for a in job["artifacts"] if a["name"] == name)
    response = httpx.get(f"{api}{listed['url']}", headers=ALICE, timeout=60)
    assert response.status_code == 200
    assert len(response.content) == listed["size"] and hashlib.sha256(response.content).hexdigest() == listed["sha256"]
    return response.content


def test_one_owner_cannot_see_another_owners_jobs(project, uploads):
    api = project.api_url
    job = submit(api, uploads.scene_zip, headers=ALICE)
    for path in ("", "/events", "/artifacts/mesh.glb"):
        response = httpx.get(f"{api}/v1/jobs/{job['id']}{path}", headers=BOB, timeout=10)
        assert response.status_code == 404 and response.json()["error"]["code"] == "job_not_found", response.text
    assert httpx.post(f"{api}/v1/jobs/{job['id']}/cancel", headers=BOB, timeout=10).status_code == 404
    listed = httpx.get(f"{api}/v1/jobs", headers=BOB, params={"limit": 200}, timeout=10).json()
    assert job["id"] not in {j["id"] for j in listed["data"]}
    unkeyed = httpx.get(f"{api}/v1/jobs/{job['id']}", timeout=10)
    assert unkeyed.status_code == 401 and unkeyed.json()["error"]["code"] == "missing_api_key"
    _succeeded(project, job["id"])


def test_the_containers_api_keeps_to_its_schema(project, tmp_path):
    report = run_schemathesis(project.api_url, tmp_path, api_key=KEYS["alice"], examples=5)
    assert_clean(report)


def test_a_sigkilled_worker_container_restarts_and_the_job_completes_once(project, uploads):
    api = project.api_url
    job = submit(api, uploads.scene_zip, headers=ALICE)
    follower = EventFollower(api, job["id"], headers=ALICE)
    wait_until(api, job["id"], mid_job, JOB_TIMEOUT_S, poll_s=0.2, headers=ALICE)
    (container,) = project.containers("reconstruct-worker")
    project.kill(container)

    job = _succeeded(project, job["id"])
    assert job["attempts"] == 2, job
    resumed = assert_each_stage_completed_once(follower)
    assert resumed, "the second attempt should have skipped the stages the first one finished"
    assert_artifacts_published_once(api, job, ALICE)


def test_jobs_complete_after_redis_restarts_without_its_data(project, uploads):
    api = project.api_url
    running = submit(api, uploads.scene_zip, headers=ALICE)
    waiting = submit(api, uploads.scene_zip, headers=ALICE)
    wait_until(api, running["id"], mid_job, JOB_TIMEOUT_S, poll_s=0.2, headers=ALICE)
    assert get_job(api, waiting["id"], ALICE)["status"] == "queued"
    # The waiting job's only message is in Redis; this loses it.
    project.restart_redis_empty()

    for job_id in (running["id"], waiting["id"]):
        job = _succeeded(project, job_id)
        assert_artifacts_published_once(api, job, ALICE)


def test_two_workers_share_ten_jobs_and_none_runs_twice(project, uploads):
    project.up("reconstruct-worker", scale={"reconstruct-worker": 2})
    project.wait_workers("reconstruct-worker", 2)
    api = project.api_url
    started = time.monotonic()
    jobs = [submit(api, uploads.scene_zip, headers=ALICE, seed=seed) for seed in range(10)]
    followers = [EventFollower(api, job["id"], headers=ALICE) for job in jobs]
    finished = [_succeeded(project, job["id"]) for job in jobs]
    assert all(job["attempts"] == 1 for job in finished), [job["attempts"] for job in finished]
    for follower in followers:
        assert not assert_each_stage_completed_once(follower), "no stage should have been resumed"
    holders = {job["id"]: _worker_of(project, job["id"]) for job in finished}
    assert len(set(holders.values())) == 2, f"both workers should have run jobs: {holders}"
    print(f"\ncompose: 10 jobs on 2 workers in {time.monotonic() - started:.0f} s")


def _worker_of(project, job_id: str) -> str:
    """The one reconstruct-worker container that ran the job (the task logs its outcome)."""
    line = f"job {job_id}: succeeded"
    names = [cid for cid in project.containers("reconstruct-worker") if line in project.container_logs(cid)]
    assert len(names) == 1, f"job {job_id} succeeded in {len(names)} workers"
    return names[0]
