"""The job record model: validation, copies, ids."""

from __future__ import annotations

import pytest
from g4splat_shared.enums import Method, Preset
from g4splat_shared.jobs import (
    InputKind,
    JobError,
    JobInput,
    JobRecord,
    JobStatus,
    is_job_id,
    job_id_for,
    new_job_id,
)
from pydantic import ValidationError


def make_record(**changes) -> JobRecord:
    data = dict(
        id=new_job_id(),
        owner="alice",
        method=Method.TWO_DGS,
        preset=Preset.TEST,
        seed=3,
        input=JobInput(kind=InputKind.SCENE, path="input", files=2, images=2, bytes=10, posed=False),
    )
    data.update(changes)
    return JobRecord(**data)


def test_terminal_statuses_are_exactly_the_final_ones():
    assert {s for s in JobStatus if s.is_terminal} == {JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELED}


def test_new_record_starts_queued_with_nothing_done():
    record = make_record()
    assert record.status is JobStatus.QUEUED
    assert record.progress == 0.0 and record.attempts == 0 and record.lease is None
    assert not record.cancel_requested and record.artifacts == [] and record.error is None


def test_evolve_returns_a_validated_copy_and_leaves_the_original():
    record = make_record()
    failed = record.evolve(status=JobStatus.FAILED, error=JobError(code="bad_input", message="no images"))
    assert failed.status is JobStatus.FAILED and failed.error.code == "bad_input"
    assert record.status is JobStatus.QUEUED and record.error is None
    with pytest.raises(ValidationError):
        record.evolve(progress=1.5)
    with pytest.raises(ValidationError):
        record.evolve(attempts=-1)


def test_record_is_frozen():
    record = make_record()
    with pytest.raises(ValidationError):
        record.status = JobStatus.RUNNING


def test_json_round_trip_keeps_every_field():
    record = make_record(views=5, idempotency_key="abc", cancel_requested=True)
    assert JobRecord.model_validate_json(record.model_dump_json()) == record


def test_record_refuses_ids_that_are_not_job_ids():
    with pytest.raises(ValidationError):
        make_record(id="../../etc")


def test_job_ids():
    ids = {new_job_id() for _ in range(100)}
    assert len(ids) == 100 and all(is_job_id(i) for i in ids)
    assert not is_job_id("../" + "a" * 29) and not is_job_id("A" * 32) and not is_job_id("")


def test_keyed_ids_depend_on_owner_and_key_only():
    assert job_id_for("alice", "k") == job_id_for("alice", "k")
    assert job_id_for("alice", "k") != job_id_for("bob", "k")
    assert job_id_for("alice", "k") != job_id_for("alice", "k2")
    # The separator keeps ("ab", "c") and ("a", "bc") apart.
    assert job_id_for("ab", "c") != job_id_for("a", "bc")
    assert is_job_id(job_id_for("alice", "k"))
