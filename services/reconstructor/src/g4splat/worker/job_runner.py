"""Run one job for one delivery of its message: the plain function the Celery task calls.

Delivery is at least once, so a delivery may find the job finished, running elsewhere, or
abandoned by a dead worker. One attempt at a time holds the lease in the job record; every
write this module makes to the record goes through `guarded_update`, which applies it only
while the attempt still holds an unexpired lease, in the same locked read-modify-write. An
attempt that loses its lease (it stalled past the TTL and another attempt took over, or the
job was deleted) stops at the pipeline's next check and writes nothing more.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from enum import Enum
from pathlib import Path
from typing import Any, Protocol

from g4splat_shared.artifact_store import JobNotFound, JobStore, describe_artifacts
from g4splat_shared.enums import StageStatus
from g4splat_shared.events import JobEvent, JobEventType
from g4splat_shared.jobs import JobError, JobRecord, JobStatus, Lease, StageTiming, utc_now

from g4splat.errors import UserError
from g4splat.pipeline.context import JobCanceled
from g4splat.pipeline.manifest import Manifest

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
        heartbeat_s: how often the lease is renewed (a third of the TTL by default).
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


class EventPublisher(Protocol):
    """Where live events go (Redis streams in the service); best effort, never raises."""

    def publish(self, job_id: str, event: JobEvent) -> None: ...


class Pipeline(Protocol):
    """The signature of `g4splat.pipeline.reconstruct.run_reconstruction`."""

    def __call__(self, input_path: Path, out_dir: Path, **kwargs: Any) -> Manifest: ...


def new_holder() -> str:
    """A lease holder id unique to one attempt: ``hostname:pid:uuid``."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:12]}"


def holder_is_dead_here(holder: str) -> bool:
    """Whether `holder` names a process on this host (this container) that no longer exists.

    Such a lease can be taken over at once instead of waiting out its TTL. A live process with
    a recycled pid keeps its lease until expiry, which is only slower, never wrong.
    """
    host, _, rest = holder.partition(":")
    pid_text = rest.partition(":")[0]
    if host != socket.gethostname() or not pid_text.isdigit():
        return False
    pid = int(pid_text)
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return _is_zombie(pid)


def _is_zombie(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] == "Z"


def lease_abandoned(lease: Lease | None, now: datetime) -> bool:
    """Whether no live attempt holds the job: no lease, an expired one, or a dead local holder."""
    return lease is None or lease.expires_at <= now or holder_is_dead_here(lease.holder)


def guarded_update(
    store: JobStore, job_id: str, holder: str, attempt: int, change: Callable[[JobRecord], JobRecord]
) -> bool:
    """Apply `change` to the record only if (holder, attempt) holds an unexpired lease.

    The check and the write happen under the record's lock, so a stale attempt can never
    overwrite what the attempt that took over wrote. Returns whether the change was applied.
    """
    applied: list[bool] = []

    def apply(record: JobRecord) -> JobRecord:
        lease = record.lease
        if lease is None or lease.holder != holder or lease.attempt != attempt or lease.expires_at <= utc_now():
            return record
        applied.append(True)
        return change(record)

    try:
        store.update(job_id, apply)
    except JobNotFound:
        return False
    return bool(applied)


class LeaseHeartbeat:
    """Renews the attempt's lease in a background thread; sets `lost` when renewal is refused."""

    def __init__(self, store: JobStore, job_id: str, holder: str, attempt: int, config: RunnerConfig) -> None:
        self.store, self.job_id, self.holder, self.attempt, self.config = store, job_id, holder, attempt, config
        self.lost = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"lease-{job_id[:8]}", daemon=True)

    def __enter__(self) -> LeaseHeartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        last_renewal = time.monotonic()
        while not self._stop.wait(self.config.renew_every_s):
            try:
                renewed = self.store.renew_lease(self.job_id, self.holder, self.attempt, self.config.lease_ttl_s)
            except OSError:
                # A hiccup of the store: keep trying until the lease would have expired anyway.
                log.warning("renewing the lease of job %s failed", self.job_id, exc_info=True)
                renewed = time.monotonic() - last_renewal < self.config.lease_ttl_s
            else:
                last_renewal = time.monotonic() if renewed else last_renewal
            if not renewed:
                log.warning("job %s: attempt %d lost its lease; stopping", self.job_id, self.attempt)
                self.lost.set()
                return


class AttemptGuard:
    """The pipeline's `is_canceled`: true once a cancel is requested or the lease is lost."""

    def __init__(self, store: JobStore, job_id: str, holder: str, attempt: int, heartbeat: LeaseHeartbeat, poll_s: float) -> None:
        self.store, self.job_id, self.holder, self.attempt = store, job_id, holder, attempt
        self.heartbeat = heartbeat
        self.poll_s = poll_s
        self.cancel_requested = False
        self._last_poll = float("-inf")

    @property
    def lease_lost(self) -> bool:
        return self.heartbeat.lost.is_set()

    def __call__(self) -> bool:
        if self.lease_lost or self.cancel_requested:
            return True
        now = time.monotonic()
        if now - self._last_poll < self.poll_s:
            return False
        self._last_poll = now
        record = self.store.get(self.job_id)
        if record is None or not self.store.holds_lease(self.job_id, self.holder, self.attempt):
            self.heartbeat.lost.set()
            return True
        self.cancel_requested = record.cancel_requested
        return self.cancel_requested


class RecordProgress:
    """The pipeline's progress sink: stage and progress into the record, events to Redis."""

    def __init__(self, store: JobStore, job_id: str, holder: str, attempt: int, events: EventPublisher, config: RunnerConfig) -> None:
        self.store, self.job_id, self.holder, self.attempt = store, job_id, holder, attempt
        self.events = events
        self.config = config
        self.lost = False
        self._index = 0
        self._total = 1
        self._last_write = float("-inf")

    def _overall(self, fraction: float) -> float:
        return min(1.0, (self._index + fraction) / max(self._total, 1))

    def _write(self, change: Callable[[JobRecord], JobRecord]) -> None:
        if not guarded_update(self.store, self.job_id, self.holder, self.attempt, change):
            self.lost = True

    def stage_started(self, name: str, index: int, total: int) -> None:
        self._index, self._total = index, total
        progress = self._overall(0.0)
        self._write(lambda r: r.evolve(stage=name, progress=progress, stages=_with_stage(r.stages, name, StageStatus.RUNNING, started=True)))
        self._last_write = time.monotonic()
        self.events.publish(self.job_id, JobEvent(type=JobEventType.STAGE_STARTED, stage=name, progress=progress))

    def stage_progress(self, name: str, fraction: float, message: str = "") -> None:
        now = time.monotonic()
        if now - self._last_write < self.config.progress_write_s:
            return
        self._last_write = now
        progress = self._overall(fraction)
        self._write(lambda r: r.evolve(progress=max(r.progress, progress)))
        self.events.publish(self.job_id, JobEvent(type=JobEventType.STAGE_PROGRESS, stage=name, progress=progress, message=message))

    def stage_finished(self, name: str, seconds: float, skipped: bool) -> None:
        progress = self._overall(1.0)
        self._write(
            lambda r: r.evolve(
                progress=max(r.progress, progress),
                stages=_with_stage(r.stages, name, StageStatus.DONE, seconds=None if skipped else seconds),
            )
        )
        self._last_write = time.monotonic()
        note = "already done (resumed)" if skipped else f"{seconds:.2f} s"
        self.events.publish(self.job_id, JobEvent(type=JobEventType.STAGE_FINISHED, stage=name, progress=progress, message=note))


def _with_stage(
    stages: list[StageTiming], name: str, status: StageStatus, *, started: bool = False, seconds: float | None = None
) -> list[StageTiming]:
    out = []
    found = False
    for timing in stages:
        if timing.name == name:
            found = True
            timing = timing.model_copy(
                update={
                    "status": status,
                    "started_at": utc_now() if started else timing.started_at,
                    "seconds": seconds if seconds is not None else timing.seconds,
                }
            )
        out.append(timing)
    if not found:
        out.append(StageTiming(name=name, status=status, started_at=utc_now() if started else None, seconds=seconds))
    return out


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
        return record.evolve(
            status=JobStatus.FAILED,
            lease=None,
            error=JobError(
                code=WORKER_CRASHED,
                message=f"the worker running this job died {record.attempts} times (last in stage "
                f"{record.stage or 'start'}); giving up",
            ),
        )

    try:
        store.update(job_id, give_up)
    except JobNotFound:
        return False
    return bool(failed)


def _take_over_dead_local_holder(store: JobStore, job_id: str) -> None:
    record = store.get(job_id)
    lease = record.lease if record is not None else None
    if lease is not None and lease.expires_at > utc_now() and holder_is_dead_here(lease.holder):
        log.info("job %s: lease holder %s is dead; taking over", job_id, lease.holder)
        store.release_lease(job_id, lease.holder, lease.attempt)


def run_job(
    store: JobStore,
    job_id: str,
    *,
    config: RunnerConfig,
    pipeline: Pipeline,
    events: EventPublisher,
    holder: str | None = None,
    around_pipeline: Callable[[JobRecord], Any] | None = None,
) -> RunOutcome:
    """Run job `job_id` for one delivery of its message.

    Args:
        store: the artifact store holding the record, the input and the outputs.
        job_id: the job.
        config: lease and attempt settings.
        pipeline: `run_reconstruction` (tests pass fakes with its signature).
        events: where live events go.
        holder: the lease holder id of this attempt (`new_holder()` when None).
        around_pipeline: a context-manager factory entered around the pipeline call, given the
            record (the worker installs the job's inpaint client with it).
    Returns:
        What this delivery did; the record says what became of the job.
    """
    holder = holder or new_holder()
    record = store.get(job_id)
    if record is None:
        return RunOutcome(job_id, Outcome.MISSING)
    if record.status.is_terminal:
        return RunOutcome(job_id, Outcome.ALREADY_FINAL)
    _take_over_dead_local_holder(store, job_id)
    if fail_exhausted(store, job_id, config.max_attempts):
        events.publish(job_id, JobEvent(type=JobEventType.STATUS, status=JobStatus.FAILED, message=WORKER_CRASHED))
        return RunOutcome(job_id, Outcome.FAILED)
    try:
        attempt = store.acquire_lease(job_id, holder, config.lease_ttl_s)
    except JobNotFound:
        return RunOutcome(job_id, Outcome.MISSING)
    if attempt is None:
        record = store.get(job_id)
        final = record is None or record.status.is_terminal
        return RunOutcome(job_id, Outcome.ALREADY_FINAL if final else Outcome.BUSY)

    with LeaseHeartbeat(store, job_id, holder, attempt, config) as heartbeat:
        guard = AttemptGuard(store, job_id, holder, attempt, heartbeat, config.cancel_poll_s)
        progress = RecordProgress(store, job_id, holder, attempt, events, config)
        finish = _Finisher(store, job_id, holder, attempt, events)
        record = store.require(job_id)
        events.publish(job_id, JobEvent(type=JobEventType.STATUS, status=JobStatus.RUNNING, message=f"attempt {attempt}"))
        if record.cancel_requested:
            return finish(JobStatus.CANCELED)
        try:
            _run_pipeline(store, record, pipeline, lambda: progress.lost or guard(), progress, around_pipeline)
        except JobCanceled:
            if guard.lease_lost or progress.lost:
                return RunOutcome(job_id, Outcome.LEASE_LOST, attempt)
            return finish(JobStatus.CANCELED)
        except UserError as exc:
            return finish(JobStatus.FAILED, JobError(code=exc.code, message=exc.message))
        except Exception as exc:
            log.exception("job %s failed", job_id)
            code = getattr(exc, "code", None)
            return finish(JobStatus.FAILED, JobError(code=code if isinstance(code, str) else "stage_failed", message=_one_line(exc)))
        if guard.lease_lost or progress.lost:
            return RunOutcome(job_id, Outcome.LEASE_LOST, attempt)
        return finish(JobStatus.SUCCEEDED)


def _run_pipeline(
    store: JobStore,
    record: JobRecord,
    pipeline: Pipeline,
    is_canceled: Callable[[], bool],
    progress: RecordProgress,
    around_pipeline: Callable[[JobRecord], Any] | None,
) -> Manifest:
    scope = around_pipeline(record) if around_pipeline is not None else contextlib.nullcontext()
    with scope:
        return pipeline(
            store.input_path(record),
            store.out_dir(record.id),
            method=record.method,
            preset=record.preset,
            seed=record.seed,
            views=record.views,
            inpainter=record.inpainter,
            progress=progress,
            is_canceled=is_canceled,
        )


class _Finisher:
    """Writes the attempt's final status, publishing the artifacts of a success once."""

    def __init__(self, store: JobStore, job_id: str, holder: str, attempt: int, events: EventPublisher) -> None:
        self.store, self.job_id, self.holder, self.attempt, self.events = store, job_id, holder, attempt, events

    def __call__(self, status: JobStatus, error: JobError | None = None) -> RunOutcome:
        if not self.store.holds_lease(self.job_id, self.holder, self.attempt):
            return RunOutcome(self.job_id, Outcome.LEASE_LOST, self.attempt)
        artifacts = describe_artifacts(self.store.out_dir(self.job_id)) if status is JobStatus.SUCCEEDED else []

        def finalize(record: JobRecord) -> JobRecord:
            changes: dict[str, Any] = {"status": status, "error": error, "lease": None}
            if status is JobStatus.SUCCEEDED:
                changes["progress"] = 1.0
                # Published once: a later delivery that gets here again keeps the first list.
                if not record.artifacts:
                    changes["artifacts"] = artifacts
            return record.evolve(**changes)

        if not guarded_update(self.store, self.job_id, self.holder, self.attempt, finalize):
            return RunOutcome(self.job_id, Outcome.LEASE_LOST, self.attempt)
        message = error.message if error is not None else ""
        self.events.publish(self.job_id, JobEvent(type=JobEventType.STATUS, status=status, progress=1.0 if status is JobStatus.SUCCEEDED else None, message=message))
        return RunOutcome(self.job_id, Outcome(status.value), self.attempt)


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: " + " ".join(str(exc).split())
