"""Faults on real processes: a killed pool child, a killed worker, Redis losing its data, cancel."""

from __future__ import annotations

import hashlib
import os
import re
import signal
from collections import Counter

import pytest
from service_client import EventFollower, download, get_job, submit, wait_final, wait_until

pytestmark = pytest.mark.integration

JOB_TIMEOUT_S = 150


def _mid_job(job: dict) -> bool:
    """Running, with at least one stage done and at least one to go."""
    done = [s for s in job["stages"] if s["status"] == "done"]
    return job["status"] == "running" and len(done) >= 1 and job["stage"] not in ("", None)


def _assert_each_stage_completed_once(follower: EventFollower) -> Counter:
    """Every stage finished by exactly one attempt (others skipped it): its outputs were written once."""
    follower.join()
    runs = Counter(
        data["stage"]
        for kind, data in follower.events
        if kind == "stage_finished" and "resumed" not in data["message"]
    )
    assert runs and set(runs.values()) == {1}, runs
    return Counter(
        data["stage"] for kind, data in follower.events if kind == "stage_finished" and "resumed" in data["message"]
    )


def _assert_artifacts_published_once(service, job: dict) -> None:
    """Each output listed once, and what is served is what the record says was published."""
    names = [a["name"] for a in job["artifacts"]]
    assert "mesh.ply" in names and len(names) == len(set(names))
    # Archives (sha256 null) are built on first download; the published files carry their digest.
    for artifact in (a for a in job["artifacts"] if a["sha256"] is not None):
        data = download(service.api_url, job, artifact["name"])
        assert hashlib.sha256(data).hexdigest() == artifact["sha256"]


def _start(service, pool: str = "prefork") -> None:
    service.start_redis()
    service.start_api()
    service.start_reconstruct_worker(pool=pool)


def test_a_killed_pool_child_is_replaced_and_the_job_resumes(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="prefork")
    job = submit(service.api_url, scene_zip)
    follower = EventFollower(service.api_url, job["id"])
    wait_until(service.api_url, job["id"], _mid_job, timeout_s=JOB_TIMEOUT_S)
    (child,) = service.pool_children("reconstruct-worker")
    os.kill(child, signal.SIGKILL)

    job = wait_final(service.api_url, job["id"], timeout_s=JOB_TIMEOUT_S)
    assert job["status"] == "succeeded", job
    assert job["attempts"] == 2
    resumed = _assert_each_stage_completed_once(follower)
    assert resumed, "the second attempt should have skipped the stages the first one finished"
    _assert_artifacts_published_once(service, job)


def test_a_killed_worker_is_replaced_and_the_job_resumes(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="solo")
    job = submit(service.api_url, scene_zip)
    follower = EventFollower(service.api_url, job["id"])
    wait_until(service.api_url, job["id"], _mid_job, timeout_s=JOB_TIMEOUT_S)
    service.kill("reconstruct-worker", signal.SIGKILL)
    assert get_job(service.api_url, job["id"])["status"] == "running"

    service.start_reconstruct_worker(pool="solo", name="reconstruct-worker-2")
    job = wait_final(service.api_url, job["id"], timeout_s=JOB_TIMEOUT_S)
    assert job["status"] == "succeeded", job
    assert job["attempts"] == 2
    assert _assert_each_stage_completed_once(follower)
    _assert_artifacts_published_once(service, job)


def test_jobs_survive_redis_losing_all_its_data(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="prefork")
    running = submit(service.api_url, scene_zip)
    waiting = submit(service.api_url, scene_zip)
    wait_until(service.api_url, running["id"], _mid_job, timeout_s=JOB_TIMEOUT_S)
    assert get_job(service.api_url, waiting["id"])["status"] == "queued"
    # The waiting job's only message is in Redis; this loses it.
    service.restart_redis_empty()

    for job_id in (running["id"], waiting["id"]):
        job = wait_final(service.api_url, job_id, timeout_s=JOB_TIMEOUT_S)
        assert job["status"] == "succeeded", job
        _assert_artifacts_published_once(service, job)
    log = service.log_path("reconstruct-worker").read_text(errors="replace")
    assert re.search(rf"reconciler: requeued \[[^\]]*{waiting['id']}", log), "the reconciler should have re-enqueued it"


def test_a_running_job_can_be_canceled(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="prefork")
    job = submit(service.api_url, scene_zip)
    wait_until(service.api_url, job["id"], _mid_job, timeout_s=JOB_TIMEOUT_S)
    import httpx

    response = httpx.post(f"{service.api_url}/v1/jobs/{job['id']}/cancel", timeout=10)
    assert response.status_code == 200 and response.json()["cancel_requested"]
    job = wait_final(service.api_url, job["id"], timeout_s=30)
    assert job["status"] == "canceled", job
    assert job["artifacts"] == [] and job["attempts"] == 1
