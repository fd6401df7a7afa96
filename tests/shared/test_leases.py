"""The lease in a job record: claimed, renewed, expired, taken over, released."""

from __future__ import annotations

from datetime import timedelta

import pytest
from g4splat_shared.artifact_store import JobNotFound, JobStore
from g4splat_shared.jobs import JobStatus
from g4splat_shared.leases import acquire_lease, holds_lease, release_lease, renew_lease
from job_store_factories import FakeClock, create_job, make_record


def test_lease_acquire_renew_expire_and_take_over(store: JobStore, clock: FakeClock):
    record = create_job(store, make_record())
    assert acquire_lease(store, record.id, "w1", ttl_s=10) == 1
    claimed = store.require(record.id)
    assert claimed.status is JobStatus.RUNNING and claimed.attempts == 1
    assert claimed.lease.holder == "w1" and claimed.lease.expires_at == clock() + timedelta(seconds=10)
    assert holds_lease(store, record.id, "w1", 1)

    assert acquire_lease(store, record.id, "w2", ttl_s=10) is None
    clock.advance(8)
    assert renew_lease(store, record.id, "w1", 1, ttl_s=10)
    clock.advance(8)
    assert acquire_lease(store, record.id, "w2", ttl_s=10) is None
    assert holds_lease(store, record.id, "w1", 1)

    clock.advance(3)
    assert not holds_lease(store, record.id, "w1", 1)
    assert acquire_lease(store, record.id, "w2", ttl_s=10) == 2
    assert not renew_lease(store, record.id, "w1", 1, ttl_s=10)
    assert not release_lease(store, record.id, "w1", 1)
    assert holds_lease(store, record.id, "w2", 2)
    assert store.require(record.id).attempts == 2

    assert release_lease(store, record.id, "w2", 2)
    assert store.require(record.id).lease is None
    assert not holds_lease(store, record.id, "w2", 2)


def test_expired_lease_nobody_took_can_still_be_renewed(store: JobStore, clock: FakeClock):
    record = create_job(store, make_record())
    assert acquire_lease(store, record.id, "w1", ttl_s=1) == 1
    clock.advance(5)
    assert renew_lease(store, record.id, "w1", 1, ttl_s=10)
    assert holds_lease(store, record.id, "w1", 1)


def test_terminal_jobs_grant_no_lease(store: JobStore):
    for status in (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELED):
        record = create_job(store, make_record(status=status))
        assert acquire_lease(store, record.id, "w1", ttl_s=10) is None
        assert store.require(record.id).attempts == 0


def test_lease_calls_on_a_deleted_job(store: JobStore):
    record = create_job(store, make_record())
    assert acquire_lease(store, record.id, "w1", ttl_s=10) == 1
    store.delete(record.id)
    assert not holds_lease(store, record.id, "w1", 1)
    assert not renew_lease(store, record.id, "w1", 1, ttl_s=10)
    assert not release_lease(store, record.id, "w1", 1)
    with pytest.raises(JobNotFound):
        acquire_lease(store, record.id, "w1", ttl_s=10)
