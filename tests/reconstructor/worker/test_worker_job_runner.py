"""The job runner with fake stages: success, resume, lease loss, attempt cap, cancel, errors."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from datetime import timedelta

import pytest
from g4splat_shared.artifact_store import JobStore
from g4splat_shared.jobs import JobStatus, Lease, utc_now
from g4splat_shared.leases import acquire_lease, guarded_update, holder_is_dead_here, new_holder
from worker_fake_jobs import (
    BadInputStage,
    Counts,
    CrashStage,
    RecordedEvents,
    SlowStage,
    WriteStage,
    create_job,
    fake_pipeline,
)

from g4splat.worker.job_runner import Outcome, RunnerConfig, run_job

FAST = RunnerConfig(lease_ttl_s=1.0, max_attempts=3, heartbeat_s=0.1, cancel_poll_s=0.02, progress_write_s=0.0)


@pytest.fixture
def store(tmp_path):
    return JobStore(tmp_path / "store")


def _run(store, job_id, stages, events=None):
    return run_job(store, job_id, config=FAST, pipeline=fake_pipeline(stages), events=events or RecordedEvents())


def _expire_lease(store, job_id):
    past = utc_now() - timedelta(seconds=1)
    store.update(job_id, lambda r: r.evolve(lease=r.lease.model_copy(update={"expires_at": past})))


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_job_runs_to_success_and_publishes_its_artifacts(store):
    job = create_job(store)
    counts = Counts()
    events = RecordedEvents()
    stages = [WriteStage("train", counts), WriteStage("export", counts, ("mesh.ply", "mesh.glb"))]
    result = _run(store, job.id, stages, events)

    record = store.require(job.id)
    assert result.outcome is Outcome.SUCCEEDED and result.attempt == 1
    assert record.status is JobStatus.SUCCEEDED and record.progress == 1.0
    assert record.lease is None and record.attempts == 1 and record.error is None
    assert sorted(a.name for a in record.artifacts) == ["mesh.glb", "mesh.ply"]
    assert [s.name for s in record.stages] == ["train", "export"]
    assert events.types() == [
        ("status", "running"),
        ("stage_started", "train"),
        ("stage_finished", "train"),
        ("stage_started", "export"),
        ("stage_finished", "export"),
        ("status", "succeeded"),
    ]


def test_a_redelivered_job_resumes_at_the_first_unfinished_stage(store):
    job = create_job(store)
    counts = Counts()
    stages = [
        WriteStage("train", counts, ("splats.ply",)),
        CrashStage("mesh", counts),
        WriteStage("export", counts, ("mesh.ply",)),
    ]
    with pytest.raises(SystemExit):
        _run(store, job.id, stages)
    assert store.require(job.id).status is JobStatus.RUNNING
    _expire_lease(store, job.id)

    result = _run(store, job.id, stages)
    assert result.outcome is Outcome.SUCCEEDED and result.attempt == 2
    assert counts.stages == {"train": 1, "mesh": 2, "export": 1}
    assert counts.writes == {"splats.ply": 1, "mesh.ply": 1}
    assert store.require(job.id).attempts == 2


def test_an_attempt_that_loses_its_lease_stops_without_writing(store):
    job = create_job(store)
    counts = Counts()
    slow = SlowStage("train", counts, seconds=10.0)
    stages = [slow, WriteStage("export", counts, ("mesh.ply",))]
    outcome = {}
    thread = threading.Thread(target=lambda: outcome.setdefault("r", _run(store, job.id, stages)))
    thread.start()
    assert slow.entered.wait(5)
    usurper = Lease(holder="elsewhere:1:x", attempt=2, expires_at=utc_now() + timedelta(seconds=60))
    store.update(job.id, lambda r: r.evolve(lease=usurper, attempts=2))
    thread.join(10)

    record = store.require(job.id)
    assert outcome["r"].outcome is Outcome.LEASE_LOST
    assert record.lease == usurper and record.status is JobStatus.RUNNING
    assert record.artifacts == [] and counts.stages["export"] == 0
    assert not (store.out_dir(job.id) / "mesh.ply").exists()


def test_guarded_update_refuses_a_stale_attempt(store):
    job = create_job(store)
    holder = new_holder()
    attempt = acquire_lease(store, job.id, holder, 30)
    assert guarded_update(store, job.id, holder, attempt, lambda r: r.evolve(progress=0.5))
    assert not guarded_update(store, job.id, holder, attempt + 1, lambda r: r.evolve(progress=0.9))
    assert not guarded_update(store, job.id, "someone-else", attempt, lambda r: r.evolve(progress=0.9))
    # Expired but not taken over: still this attempt's (its heartbeat was only late).
    _expire_lease(store, job.id)
    assert guarded_update(store, job.id, holder, attempt, lambda r: r.evolve(progress=0.6))
    assert acquire_lease(store, job.id, "elsewhere:1:x", 30) == attempt + 1
    assert not guarded_update(store, job.id, holder, attempt, lambda r: r.evolve(progress=0.9))
    assert store.require(job.id).progress == 0.6


def test_a_late_heartbeat_does_not_lose_a_lease_nobody_took(store):
    job = create_job(store)
    counts = Counts()
    slow = SlowStage("train", counts, seconds=1.0)
    outcome = {}
    thread = threading.Thread(target=lambda: outcome.setdefault("r", _run(store, job.id, [slow])))
    thread.start()
    assert slow.entered.wait(5)
    _expire_lease(store, job.id)
    thread.join(10)
    assert outcome["r"].outcome is Outcome.SUCCEEDED
    assert store.require(job.id).status is JobStatus.SUCCEEDED


def test_a_job_that_keeps_killing_its_worker_fails_after_the_attempt_cap(store):
    job = create_job(store)
    counts = Counts()
    stages = [CrashStage("train", counts, times=100)]
    for _ in range(FAST.max_attempts):
        with pytest.raises(SystemExit):
            _run(store, job.id, stages)
        _expire_lease(store, job.id)

    result = _run(store, job.id, stages)
    record = store.require(job.id)
    assert result.outcome is Outcome.FAILED
    assert record.status is JobStatus.FAILED and record.error.code == "worker_crashed"
    assert record.attempts == FAST.max_attempts and record.lease is None
    assert counts.stages["train"] == FAST.max_attempts


def test_a_delivery_while_another_attempt_runs_does_nothing(store):
    job = create_job(store)
    other = new_holder()
    acquire_lease(store, job.id, other, 60)
    counts = Counts()
    result = _run(store, job.id, [WriteStage("train", counts)])
    assert result.outcome is Outcome.BUSY
    assert counts.stages["train"] == 0
    assert store.require(job.id).lease.holder == other


def test_a_lease_held_by_a_dead_process_here_is_taken_over_at_once(store):
    job = create_job(store)
    dead = f"{new_holder().split(':')[0]}:{_dead_pid()}:gone"
    assert holder_is_dead_here(dead) and not holder_is_dead_here(new_holder())
    acquire_lease(store, job.id, dead, 600)
    result = _run(store, job.id, [WriteStage("train", Counts())])
    assert result.outcome is Outcome.SUCCEEDED and result.attempt == 2


def test_a_holder_in_another_pid_namespace_of_this_host_is_never_judged_dead():
    """Containers with host networking share the host name, not the pids: wait for the TTL."""
    space = new_holder().split(":")[0]
    host = socket.gethostname()
    assert space.startswith(host)
    assert not holder_is_dead_here(f"{host}.1:{_dead_pid()}:elsewhere")


def test_cancel_stops_a_running_job(store):
    job = create_job(store)
    counts = Counts()
    slow = SlowStage("train", counts, seconds=10.0)
    events = RecordedEvents()
    outcome = {}
    stages = [slow, WriteStage("export", counts)]
    thread = threading.Thread(target=lambda: outcome.setdefault("r", _run(store, job.id, stages, events)))
    thread.start()
    assert slow.entered.wait(5)
    started = time.monotonic()
    store.update(job.id, lambda r: r.evolve(cancel_requested=True))
    thread.join(10)

    record = store.require(job.id)
    assert outcome["r"].outcome is Outcome.CANCELED
    assert time.monotonic() - started < 5
    assert record.status is JobStatus.CANCELED and record.lease is None
    assert counts.stages["export"] == 0
    assert events.types()[-1] == ("status", "canceled")


def test_bad_input_fails_the_job_with_its_code(store):
    job = create_job(store)
    result = _run(store, job.id, [BadInputStage()])
    record = store.require(job.id)
    assert result.outcome is Outcome.FAILED
    assert record.error.code == "no_images" and "no images" in record.error.message


def test_a_finished_or_deleted_job_is_left_alone(store):
    job = create_job(store)
    counts = Counts()
    assert _run(store, job.id, [WriteStage("train", counts)]).outcome is Outcome.SUCCEEDED
    assert _run(store, job.id, [WriteStage("train", counts)]).outcome is Outcome.ALREADY_FINAL
    assert counts.stages["train"] == 1
    store.delete(job.id)
    assert _run(store, job.id, [WriteStage("train", counts)]).outcome is Outcome.MISSING
