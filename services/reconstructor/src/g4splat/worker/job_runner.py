"""Run one job for one delivery of its message: the plain function the Celery task calls.

Delivery is at least once, so a delivery may find the job finished, running elsewhere, or
abandoned by a dead worker. One attempt at a time holds the lease in the job record, and every
write an attempt makes to the record goes through `guarded_update`, which applies it only while
the record's lease is still this attempt's, in the same locked read-modify-write. An attempt
that loses its lease (it stalled past the TTL and another took over, or the job was deleted)
stops at the pipeline's next check and writes nothing more: not its progress, not its status,
not its artifacts.

Checkpoints belong to the pipeline: its stages publish their outputs atomically and leave done
markers, so the next attempt resumes at the first unfinished stage. Artifacts are published by
listing them in the record, once.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, Protocol

from g4splat_shared.artifact_store import JobNotFound, JobStore, describe_artifacts
from g4splat_shared.events import JobEvent, JobEventType
from g4splat_shared.jobs import JobError, JobRecord, JobStatus, utc_now
from g4splat_shared.leases import (
    LeaseHeartbeat,
    acquire_lease,
    guarded_update,
    lease_abandoned,
    lease_is,
    new_holder,
    take_over_dead_local_holder,
)

from g4splat.core.errors import UserError
from g4splat.job.context import JobCanceled
from g4splat.job.manifest import Manifest
from g4splat.worker.attempt import AttemptGuard, EventPublisher, RecordProgress

log = logging.getLogger(__name__)

WORKER_CRASHED = "worker_crashed"


class Outcome(str, Enum):
    """What one delivery did."""

    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELED = "canceled"
    LEASE_LOST = "lease_lost"
    BUSY = "busy"
    ALREADY_FINAL = "already_final"
    MISSING = "missing"


@dataclass(frozen=True)
class RunOutcome:
    job_id: str
    outcome: Outcome
    attempt: int | None = None


@dataclass(frozen=True)
class RunnerConfig:
    """How attempts are leased.

    Attributes:
        lease_ttl_s: a lease not renewed for this long counts as abandoned.
        max_attempts: attempts a job gets; a delivery past them fails the job (`worker_crashed`).
        heartbeat_s: how often the lease is renewed (a third of the TTL when None).
        cancel_poll_s: how often the pipeline's cancellation check reads the record.
        progress_write_s: the least time between two progress writes of the record.
    """

    lease_ttl_s: float
    max_attempts: int
    heartbeat_s: float | None = None
    cancel_poll_s: float = 0.5
    progress_write_s: float = 1.0

    @property
    def renew_every_s(self) -> float:
        return self.heartbeat_s if self.heartbeat_s is not None else self.lease_ttl_s / 3.0


class Pipeline(Protocol):
    """The signature of `g4splat.methods.reconstruct.run_reconstruction`."""

    def __call__(self, input_path: Path, out_dir: Path, **kwargs: Any) -> Manifest: ...


def fail_exhausted(store: JobStore, job_id: str, max_attempts: int) -> bool:
    """Fail the job (`worker_crashed`) if it used up its attempts and no live attempt holds it.

    Returns whether it did. The reconciler and every delivery call it, so a job whose every
    attempt kills its worker ends instead of being retried forever.
    """
    failed: list[bool] = []

    def give_up(record: JobRecord) -> JobRecord:
        if record.status.is_terminal or record.attempts < max_attempts or not lease_abandoned(record.lease, utc_now()):
            return record
        failed.append(True)
        message = (
            f"the worker running this job died {record.attempts} times "
            f"(last in stage {record.stage or 'start'}); giving up"
        )
        return record.evolve(status=JobStatus.FAILED, lease=None, error=JobError(code=WORKER_CRASHED, message=message))

    try:
        store.update(job_id, give_up)
    except JobNotFound:
        return False
    return bool(failed)


def run_job(
    store: JobStore,
    job_id: str,
    *,
    config: RunnerConfig,
    pipeline: Pipeline,
    events: EventPublisher,
    holder: str | None = None,
    pipeline_options: Callable[[JobRecord], dict[str, Any]] | None = None,
) -> RunOutcome:
    """Run job `job_id` for one delivery of its message.

    Args:
        store: the artifact store holding the record, the input and the outputs.
        job_id: the job.
        config: lease and attempt settings.
        pipeline: `run_reconstruction` (tests pass fakes with its signature).
        events: where live events go.
        holder: the lease holder id of this attempt (`new_holder()` when None).
        pipeline_options: given the record, more keyword arguments of the pipeline call (the
            worker passes the job's inpaint client).
    Returns:
        What this delivery did; the record says what became of the job.
    """
    holder = holder or new_holder()
    record = store.get(job_id)
    if record is None:
        return RunOutcome(job_id, Outcome.MISSING)
    if record.status.is_terminal:
        return RunOutcome(job_id, Outcome.ALREADY_FINAL)
    take_over_dead_local_holder(store, job_id)
    if fail_exhausted(store, job_id, config.max_attempts):
        events.publish(job_id, JobEvent(type=JobEventType.STATUS, status=JobStatus.FAILED, message=WORKER_CRASHED))
        return RunOutcome(job_id, Outcome.FAILED)
    try:
        attempt = acquire_lease(store, job_id, holder, config.lease_ttl_s)
    except JobNotFound:
        return RunOutcome(job_id, Outcome.MISSING)
    if attempt is None:
        record = store.get(job_id)
        final = record is None or record.status.is_terminal
        return RunOutcome(job_id, Outcome.ALREADY_FINAL if final else Outcome.BUSY)

    heartbeat = LeaseHeartbeat(store, job_id, holder, attempt, config.lease_ttl_s, config.renew_every_s)
    with heartbeat:
        return _run_attempt(store, job_id, holder, attempt, heartbeat.lost, config, pipeline, events, pipeline_options)


def _run_attempt(
    store: JobStore,
    job_id: str,
    holder: str,
    attempt: int,
    lost: threading.Event,
    config: RunnerConfig,
    pipeline: Pipeline,
    events: EventPublisher,
    pipeline_options: Callable[[JobRecord], dict[str, Any]] | None,
) -> RunOutcome:
    guard = AttemptGuard(store, job_id, holder, attempt, lost, config.cancel_poll_s)
    progress = RecordProgress(store, job_id, holder, attempt, events, lost, config.progress_write_s)
    finish = _Finisher(store, job_id, holder, attempt, events)
    record = store.require(job_id)
    events.publish(job_id, JobEvent(type=JobEventType.STATUS, status=JobStatus.RUNNING, message=f"attempt {attempt}"))
    if record.cancel_requested:
        return finish(JobStatus.CANCELED)
    options = pipeline_options(record) if pipeline_options is not None else {}
    try:
        pipeline(
            store.input_path(record),
            store.out_dir(record.id),
            method=record.method,
            preset=record.preset,
            seed=record.seed,
            views=record.views,
            inpainter=record.inpainter,
            progress=progress,
            is_canceled=guard,
            **options,
        )
    except JobCanceled:
        if lost.is_set():
            return RunOutcome(job_id, Outcome.LEASE_LOST, attempt)
        return finish(JobStatus.CANCELED)
    except UserError as exc:
        return finish(JobStatus.FAILED, JobError(code=exc.code, message=exc.message))
    except Exception as exc:
        log.exception("job %s failed", job_id)
        code = getattr(exc, "code", None)
        error = JobError(code=code if isinstance(code, str) else "stage_failed", message=_one_line(exc))
        return finish(JobStatus.FAILED, error)
    if lost.is_set():
        return RunOutcome(job_id, Outcome.LEASE_LOST, attempt)
    return finish(JobStatus.SUCCEEDED)


class _Finisher:
    """Writes the attempt's final status, publishing the artifacts of a success once."""

    def __init__(self, store: JobStore, job_id: str, holder: str, attempt: int, events: EventPublisher) -> None:
        self.store, self.job_id, self.holder, self.attempt, self.events = store, job_id, holder, attempt, events

    def __call__(self, status: JobStatus, error: JobError | None = None) -> RunOutcome:
        lost = RunOutcome(self.job_id, Outcome.LEASE_LOST, self.attempt)
        # Checked before hashing the outputs, and again in the locked write that publishes them.
        current = self.store.get(self.job_id)
        if current is None or not lease_is(current.lease, self.holder, self.attempt):
            return lost
        succeeded = status is JobStatus.SUCCEEDED
        artifacts = describe_artifacts(self.store.out_dir(self.job_id)) if succeeded else []

        def finalize(record: JobRecord) -> JobRecord:
            changes: dict[str, Any] = {"status": status, "error": error, "lease": None}
            if succeeded:
                changes["progress"] = 1.0
                # Published once: a later attempt that gets here again keeps the first list.
                if not record.artifacts:
                    changes["artifacts"] = artifacts
            return record.evolve(**changes)

        if not guarded_update(self.store, self.job_id, self.holder, self.attempt, finalize):
            return lost
        event = JobEvent(
            type=JobEventType.STATUS,
            status=status,
            progress=1.0 if succeeded else None,
            message=error.message if error is not None else "",
        )
        self.events.publish(self.job_id, event)
        return RunOutcome(self.job_id, Outcome(status.value), self.attempt)


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: " + " ".join(str(exc).split())
