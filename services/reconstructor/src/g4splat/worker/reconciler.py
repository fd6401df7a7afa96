"""Re-enqueue jobs whose message was lost; fail jobs whose attempts are used up.

The job records are the truth and Redis is disposable, so every worker process runs this at
start and then periodically. A job is re-enqueued when its record says it still needs a worker
but nothing suggests a message for it is on its way:

- queued, no live lease, older than the grace period, and no enqueue marker in Redis (the
  marker is gone when Redis lost its data, or expired with the visibility timeout);
- running, but its lease is abandoned (expired, or its holder died on this host), and no
  enqueue was made since that attempt started (the marker's attempt count is older).

Duplicates this may send are absorbed by the lease and by terminal statuses.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import timedelta

import redis
from g4splat_shared.artifact_store import JobNotFound, JobStore
from g4splat_shared.jobs import JobRecord, JobStatus, utc_now
from g4splat_shared.leases import lease_abandoned
from kombu.exceptions import OperationalError

from g4splat.worker.job_runner import fail_exhausted

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReconcileReport:
    """What one pass did, by job id."""

    requeued: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)


def needs_enqueue(record: JobRecord, marker_attempts: int | None, grace_s: float) -> bool:
    """Whether `record` needs a new message, given the enqueue marker (None when absent)."""
    now = utc_now()
    if record.status is JobStatus.QUEUED:
        if not lease_abandoned(record.lease, now) or marker_attempts is not None:
            return False
        return now - record.updated_at >= timedelta(seconds=grace_s)
    if record.status is JobStatus.RUNNING:
        if not lease_abandoned(record.lease, now):
            return False
        return marker_attempts is None or marker_attempts < record.attempts
    return False


def reconcile_once(
    store: JobStore,
    *,
    max_attempts: int,
    grace_s: float,
    marker: Callable[[str], int | None],
    enqueue: Callable[[str, int], None],
) -> ReconcileReport:
    """One pass over every job in the store.

    Args:
        store: the artifact store.
        max_attempts: jobs past it with no live attempt are failed (`worker_crashed`).
        grace_s: how old a queued job without a marker must be before it is re-enqueued.
        marker: job id -> attempt count of its latest enqueue, None when unknown.
        enqueue: (job id, attempts) -> sends a message (and sets the marker).
    """
    report = ReconcileReport()
    for job_id in store.ids():
        record = store.get(job_id)
        if record is None or record.status.is_terminal:
            continue
        try:
            if fail_exhausted(store, job_id, max_attempts):
                report.failed.append(job_id)
                continue
        except JobNotFound:
            continue
        if needs_enqueue(record, marker(job_id), grace_s):
            enqueue(job_id, record.attempts)
            report.requeued.append(job_id)
    return report


class ReconcilerThread:
    """Runs `reconcile` now and then every `interval_s` in a daemon thread until stopped."""

    def __init__(self, reconcile: Callable[[], ReconcileReport], interval_s: float) -> None:
        self.reconcile = reconcile
        self.interval_s = interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="g4splat-reconciler", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while True:
            try:
                report = self.reconcile()
                if report.requeued or report.failed:
                    log.info("reconciler: requeued %s, failed %s", report.requeued, report.failed)
            except (redis.RedisError, OperationalError, OSError) as exc:
                # Redis or the store is away; the next pass tries again.
                log.warning("reconciler pass skipped: %s", exc)
            if self._stop.wait(self.interval_s):
                return
