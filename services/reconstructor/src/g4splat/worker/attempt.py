"""What the pipeline sees of a leased attempt: its cancellation check and its progress sink."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

from g4splat_shared.artifact_store import JobStore
from g4splat_shared.enums import StageStatus
from g4splat_shared.events import JobEvent, JobEventType
from g4splat_shared.jobs import JobRecord, StageTiming, utc_now
from g4splat_shared.leases import guarded_update, lease_is

from g4splat.core.cpu_threads import current_threads

RESUMED_NOTE = "already done (resumed)"


class EventPublisher(Protocol):
    """Where live events go (Redis streams in the service); best effort, never raises."""

    def publish(self, job_id: str, event: JobEvent) -> None: ...


class AttemptGuard:
    """The pipeline's `is_canceled`: true once a cancel is requested or the lease is lost.

    Reads the record at most every `poll_s`: the lease is lost once the record names another
    attempt (or the job is gone). `lost` is shared with the heartbeat and the progress sink,
    which set it when the store refuses them.
    """

    def __init__(self, store: JobStore, job_id: str, holder: str, attempt: int, lost: threading.Event, poll_s: float):
        self.store, self.job_id, self.holder, self.attempt = store, job_id, holder, attempt
        self.lost = lost
        self.poll_s = poll_s
        self.cancel_requested = False
        self._last_poll = float("-inf")

    def __call__(self) -> bool:
        if self.lost.is_set() or self.cancel_requested:
            return True
        now = time.monotonic()
        if now - self._last_poll < self.poll_s:
            return False
        self._last_poll = now
        record = self.store.get(self.job_id)
        if record is None or not lease_is(record.lease, self.holder, self.attempt):
            self.lost.set()
            return True
        self.cancel_requested = record.cancel_requested
        return self.cancel_requested


class RecordProgress:
    """The pipeline's progress sink: stage and progress into the record, events to Redis.

    Record writes go through `guarded_update`; a refused one sets `lost`. Progress within a
    stage is written at most every `write_every_s`.
    """

    def __init__(
        self,
        store: JobStore,
        job_id: str,
        holder: str,
        attempt: int,
        events: EventPublisher,
        lost: threading.Event,
        write_every_s: float,
    ) -> None:
        self.store, self.job_id, self.holder, self.attempt = store, job_id, holder, attempt
        self.events = events
        self.lost = lost
        self.write_every_s = write_every_s
        self._index = 0
        self._total = 1
        self._last_write = float("-inf")

    def _overall(self, fraction: float) -> float:
        return min(1.0, (self._index + fraction) / max(self._total, 1))

    def _write(self, change: Callable[[JobRecord], JobRecord]) -> None:
        if not guarded_update(self.store, self.job_id, self.holder, self.attempt, change):
            self.lost.set()
        self._last_write = time.monotonic()

    def _publish(self, kind: JobEventType, stage: str, progress: float, message: str = "") -> None:
        self.events.publish(self.job_id, JobEvent(type=kind, stage=stage, progress=progress, message=message))

    def stage_started(self, name: str, index: int, total: int) -> None:
        self._index, self._total = index, total
        progress = self._overall(0.0)
        threads = current_threads()
        self._write(
            lambda r: r.evolve(
                stage=name,
                progress=progress,
                stages=with_stage(r.stages, name, StageStatus.RUNNING, started=True, threads=threads),
            )
        )
        self._publish(JobEventType.STAGE_STARTED, name, progress)

    def stage_progress(self, name: str, fraction: float, message: str = "") -> None:
        if time.monotonic() - self._last_write < self.write_every_s:
            return
        progress = self._overall(fraction)
        self._write(lambda r: r.evolve(progress=max(r.progress, progress)))
        self._publish(JobEventType.STAGE_PROGRESS, name, progress, message)

    def stage_finished(self, name: str, seconds: float, skipped: bool) -> None:
        progress = self._overall(1.0)
        ran = None if skipped else seconds
        self._write(
            lambda r: r.evolve(
                progress=max(r.progress, progress), stages=with_stage(r.stages, name, StageStatus.DONE, seconds=ran)
            )
        )
        self._publish(JobEventType.STAGE_FINISHED, name, progress, RESUMED_NOTE if skipped else f"{seconds:.2f} s")


def with_stage(
    stages: list[StageTiming],
    name: str,
    status: StageStatus,
    *,
    started: bool = False,
    seconds: float | None = None,
    threads: int | None = None,
) -> list[StageTiming]:
    """`stages` with stage `name` set to `status` (appended when new); `seconds` and `threads`
    keep their old values when None."""
    out = []
    found = False
    for timing in stages:
        if timing.name == name:
            found = True
            timing = StageTiming(
                name=name,
                status=status,
                started_at=utc_now() if started else timing.started_at,
                seconds=seconds if seconds is not None else timing.seconds,
                threads=threads if threads is not None else timing.threads,
            )
        out.append(timing)
    if not found:
        out.append(
            StageTiming(
                name=name, status=status, started_at=utc_now() if started else None, seconds=seconds, threads=threads
            )
        )
    return out
