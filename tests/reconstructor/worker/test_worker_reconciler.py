"""The reconciler: which jobs get a new message, which are failed for good."""

from __future__ import annotations

import threading
from datetime import timedelta

import pytest
from g4splat_shared.artifact_store import JobStore
from g4splat_shared.jobs import JobStatus, Lease, utc_now
from g4splat_shared.leases import acquire_lease, new_holder
from worker_fake_jobs import create_job

from g4splat.worker.reconciler import ReconcileReport, ReconcilerThread, needs_enqueue, reconcile_once


@pytest.fixture
def store(tmp_path):
    return JobStore(tmp_path / "store")


def _lease(seconds: float, holder: str = "elsewhere:1:x", attempt: int = 1) -> Lease:
    return Lease(holder=holder, attempt=attempt, expires_at=utc_now() + timedelta(seconds=seconds))


def _aged(store, job_id, seconds):
    """Backdate the record's last change (the store stamps `updated_at` on every write)."""
    path = store.record_path(job_id)
    record = store.require(job_id)
    path.write_text(record.evolve(updated_at=utc_now() - timedelta(seconds=seconds)).model_dump_json())
    return store.require(job_id)


def test_queued_jobs_are_requeued_only_when_old_and_unknown_to_the_broker(store):
    young = store.require(create_job(store).id)
    old = _aged(store, create_job(store).id, 120)
    assert needs_enqueue(old, None, grace_s=30)
    assert not needs_enqueue(old, 0, grace_s=30)
    assert not needs_enqueue(young, None, grace_s=30)


def test_running_jobs_are_requeued_once_per_abandoned_attempt(store):
    job = create_job(store)
    running = store.require(job.id).evolve(status=JobStatus.RUNNING, attempts=1)
    assert not needs_enqueue(running.evolve(lease=_lease(60)), 0, grace_s=0)
    expired = running.evolve(lease=_lease(-1))
    assert needs_enqueue(expired, 0, grace_s=0)
    assert needs_enqueue(expired, None, grace_s=0)
    assert not needs_enqueue(expired, 1, grace_s=0)


def test_final_jobs_are_never_requeued(store):
    record = store.require(create_job(store).id)
    for status in (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELED):
        assert not needs_enqueue(record.evolve(status=status), None, grace_s=0)


def test_a_pass_requeues_lost_jobs_and_fails_exhausted_ones(store):
    lost_queued = _aged(store, create_job(store).id, 120).id
    in_broker = _aged(store, create_job(store).id, 120).id
    abandoned = create_job(store).id
    store.update(abandoned, lambda r: r.evolve(status=JobStatus.RUNNING, attempts=1, lease=_lease(-1)))
    exhausted = create_job(store).id
    store.update(exhausted, lambda r: r.evolve(status=JobStatus.RUNNING, attempts=3, lease=_lease(-1)))
    alive = create_job(store).id
    acquire_lease(store, alive, new_holder(), 60)

    markers = {in_broker: 0, abandoned: 0, alive: 0}
    sent = []

    def enqueue(job_id, attempts):
        sent.append((job_id, attempts))
        markers[job_id] = attempts

    def run():
        return reconcile_once(store, max_attempts=3, grace_s=30, marker=markers.get, enqueue=enqueue)

    report = run()
    assert sorted(report.requeued) == sorted([lost_queued, abandoned])
    assert report.failed == [exhausted]
    assert sorted(sent) == sorted([(lost_queued, 0), (abandoned, 1)])
    assert store.require(exhausted).error.code == "worker_crashed"
    assert run() == ReconcileReport()


def test_the_thread_runs_at_start_and_then_periodically():
    passes = []
    third = threading.Event()

    def reconcile():
        passes.append(1)
        if len(passes) >= 3:
            third.set()
        return ReconcileReport()

    thread = ReconcilerThread(reconcile, interval_s=0.01)
    thread.start()
    assert third.wait(5)
    thread.stop()
