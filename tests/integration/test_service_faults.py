"""Faults on real processes: a killed pool child, a killed worker, Redis losing its data, cancel."""

from __future__ import annotations

import os
import re
import signal

import pytest
from service_client import (
    EventFollower,
    assert_artifacts_published_once,
    assert_each_stage_completed_once,
    get_job,
    mid_job,
    submit,
    wait_final,
    wait_until,
)

pytestmark = pytest.mark.integration

JOB_TIMEOUT_S = 150


def _start(service, pool: str = "prefork") -> None:
    service.start_redis()
    service.start_api()
    service.start_reconstruct_worker(pool=pool)


def test_a_killed_pool_child_is_replaced_and_the_job_resumes(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="prefork")
    job = submit(service.api_url, scene_zip)
    follower = EventFollower(service.api_url, job["id"])
    wait_until(service.api_url, job["id"], mid_job, timeout_s=JOB_TIMEOUT_S)
    (child,) = service.pool_children("reconstruct-worker")
    os.kill(child, signal.SIGKILL)

    job = wait_final(service.api_url, job["id"], timeout_s=JOB_TIMEOUT_S)
    assert job["status"] == "succeeded", job
    assert job["attempts"] == 2
    resumed = assert_each_stage_completed_once(follower)
    assert resumed, "the second attempt should have skipped the stages the first one finished"
    assert_artifacts_published_once(service.api_url, job)


def test_a_killed_worker_is_replaced_and_the_job_resumes(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="solo")
    job = submit(service.api_url, scene_zip)
    follower = EventFollower(service.api_url, job["id"])
    wait_until(service.api_url, job["id"], mid_job, timeout_s=JOB_TIMEOUT_S)
    service.kill("reconstruct-worker", signal.SIGKILL)
    assert get_job(service.api_url, job["id"])["status"] == "running"

    service.start_reconstruct_worker(pool="solo", name="reconstruct-worker-2")
    job = wait_final(service.api_url, job["id"], timeout_s=JOB_TIMEOUT_S)
    assert job["status"] == "succeeded", job
    assert job["attempts"] == 2
    assert assert_each_stage_completed_once(follower)
    assert_artifacts_published_once(service.api_url, job)


def test_jobs_survive_redis_losing_all_its_data(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="prefork")
    running = submit(service.api_url, scene_zip)
    waiting = submit(service.api_url, scene_zip)
    wait_until(service.api_url, running["id"], mid_job, timeout_s=JOB_TIMEOUT_S)
    assert get_job(service.api_url, waiting["id"])["status"] == "queued"
    # The waiting job's only message is in Redis; this loses it.
    service.restart_redis_empty()

    for job_id in (running["id"], waiting["id"]):
        job = wait_final(service.api_url, job_id, timeout_s=JOB_TIMEOUT_S)
        assert job["status"] == "succeeded", job
        assert_artifacts_published_once(service.api_url, job)
    log = service.log_path("reconstruct-worker").read_text(errors="replace")
    assert re.search(rf"reconciler: requeued \[[^\]]*{waiting['id']}", log), "the reconciler should have re-enqueued it"


def test_a_running_job_can_be_canceled(service_processes, scene_zip):
    service = service_processes
    _start(service, pool="prefork")
    job = submit(service.api_url, scene_zip)
    wait_until(service.api_url, job["id"], mid_job, timeout_s=JOB_TIMEOUT_S)
    import httpx

    response = httpx.post(f"{service.api_url}/v1/jobs/{job['id']}/cancel", timeout=10)
    assert response.status_code == 200 and response.json()["cancel_requested"]
    job = wait_final(service.api_url, job["id"], timeout_s=30)
    assert job["status"] == "canceled", job
    assert job["artifacts"] == [] and job["attempts"] == 1
