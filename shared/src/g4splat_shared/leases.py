"""The lease of one attempt on a job: claiming it, keeping it alive, writing under it.

The lease lives in the job record (`JobRecord.lease`) and changes only through
`JobStore.update`, under the record's lock. A holder id names the attempt's process
(``hostname.nsinode:pid:uuid``), so that a lease whose process died on this host can be taken
over at once instead of waiting out its TTL. An attempt writes to the record only through
`guarded_update`, and `LeaseHeartbeat` renews its lease while it works.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable
from datetime import datetime, timedelta
from pathlib import Path

from g4splat_shared.artifact_store import JobNotFound, JobStore
from g4splat_shared.jobs import JobRecord, JobStatus, Lease, utc_now

log = logging.getLogger(__name__)


def lease_is(lease: Lease | None, holder: str, attempt: int) -> bool:
    """Whether `lease` is the one of (holder, attempt)."""
    return lease is not None and lease.holder == holder and lease.attempt == attempt


def acquire_lease(store: JobStore, job_id: str, holder: str, ttl_s: float) -> int | None:
    """Claim the job for one worker attempt; returns the attempt number, or None.

    Refuses (None) while another holder's lease is unexpired, and for terminal jobs. On
    success the record gets a new lease, `attempts` incremented and status `running`, in
    one locked write, so a cancel can never slip between the claim and the status change.
    A job with `cancel_requested` is still granted: the worker should finish it as
    canceled. Raises `JobNotFound` when there is no such job.
    """
    granted: list[int] = []

    def claim(record: JobRecord) -> JobRecord:
        now = store.now()
        lease = record.lease
        if record.status.is_terminal:
            return record
        if lease is not None and lease.holder != holder and lease.expires_at > now:
            return record
        attempt = record.attempts + 1
        granted.append(attempt)
        return record.evolve(
            status=JobStatus.RUNNING,
            attempts=attempt,
            lease=Lease(holder=holder, attempt=attempt, expires_at=now + timedelta(seconds=ttl_s)),
        )

    store.update(job_id, claim)
    return granted[0] if granted else None


def renew_lease(store: JobStore, job_id: str, holder: str, attempt: int, ttl_s: float) -> bool:
    """Extend `holder`'s lease for `attempt` by `ttl_s` from now; False if it is not theirs.

    A lease past its expiry that nobody has taken over is still renewed.
    """

    def extend(record: JobRecord) -> JobRecord:
        expires_at = store.now() + timedelta(seconds=ttl_s)
        return record.evolve(lease=Lease(holder=holder, attempt=attempt, expires_at=expires_at))

    return guarded_update(store, job_id, holder, attempt, extend)


def release_lease(store: JobStore, job_id: str, holder: str, attempt: int) -> bool:
    """Drop `holder`'s lease for `attempt`; False if it was not theirs (or the job is gone)."""
    return guarded_update(store, job_id, holder, attempt, lambda record: record.evolve(lease=None))


def holds_lease(store: JobStore, job_id: str, holder: str, attempt: int) -> bool:
    """Whether `holder` holds an unexpired lease on the job for `attempt`."""
    record = store.get(job_id)
    if record is None or record.lease is None or not lease_is(record.lease, holder, attempt):
        return False
    return record.lease.expires_at > store.now()


def guarded_update(
    store: JobStore, job_id: str, holder: str, attempt: int, change: Callable[[JobRecord], JobRecord]
) -> bool:
    """Apply `change` to the record only while its lease is still (holder, attempt)'s.

    The check and the write happen under the record's lock, so a stale attempt can never
    overwrite what the attempt that took over wrote: taking over bumps the attempt number. A
    lease that expired without anyone taking over (the heartbeat was starved) is still this
    attempt's; the heartbeat renews it. Returns whether the change was applied (False too
    when the job is gone).
    """
    applied: list[bool] = []

    def apply(record: JobRecord) -> JobRecord:
        if not lease_is(record.lease, holder, attempt):
            return record
        applied.append(True)
        return change(record)

    try:
        store.update(job_id, apply)
    except JobNotFound:
        return False
    return bool(applied)


def process_space() -> str:
    """The host and pid namespace this process's pids mean something in: ``hostname.nsinode``.

    Containers with host networking share the host's name but not its pids, so the name
    alone cannot tell whether a holder's pid is one that this process can see.
    """
    try:
        namespace = os.readlink("/proc/self/ns/pid").partition("[")[2].rstrip("]")
    except OSError:
        namespace = ""
    host = socket.gethostname()
    return f"{host}.{namespace}" if namespace else host


def new_holder() -> str:
    """A lease holder id unique to one attempt: ``hostname.nsinode:pid:uuid``."""
    return f"{process_space()}:{os.getpid()}:{uuid.uuid4().hex[:12]}"


def holder_is_dead_here(holder: str) -> bool:
    """Whether `holder` names a process of this host and pid namespace that no longer exists.

    Such a lease can be taken over at once instead of waiting out its TTL. A live process with
    a recycled pid keeps its lease until expiry, which is only slower, never wrong.
    """
    host, _, rest = holder.partition(":")
    pid_text = rest.partition(":")[0]
    if host != process_space() or not pid_text.isdigit():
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


def take_over_dead_local_holder(store: JobStore, job_id: str) -> bool:
    """Release a lease whose holder died on this host; returns whether it did."""
    record = store.get(job_id)
    lease = record.lease if record is not None else None
    if lease is None or lease.expires_at <= utc_now() or not holder_is_dead_here(lease.holder):
        return False
    log.info("job %s: lease holder %s is dead; taking over", job_id, lease.holder)
    return release_lease(store, job_id, lease.holder, lease.attempt)


class LeaseHeartbeat:
    """Renews an attempt's lease every `renew_every_s` in a thread; sets `lost` once refused.

    Use as a context manager around the attempt's work.
    """

    def __init__(
        self, store: JobStore, job_id: str, holder: str, attempt: int, ttl_s: float, renew_every_s: float
    ) -> None:
        self.store, self.job_id, self.holder, self.attempt = store, job_id, holder, attempt
        self.ttl_s, self.renew_every_s = ttl_s, renew_every_s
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
        while not self._stop.wait(self.renew_every_s):
            try:
                renewed = renew_lease(self.store, self.job_id, self.holder, self.attempt, self.ttl_s)
            except OSError:
                # A hiccup of the store: keep trying until the lease would have expired anyway.
                log.warning("renewing the lease of job %s failed", self.job_id, exc_info=True)
                renewed = time.monotonic() - last_renewal < self.ttl_s
            else:
                if renewed:
                    last_renewal = time.monotonic()
            if not renewed:
                log.warning("job %s: attempt %d lost its lease; stopping", self.job_id, self.attempt)
                self.lost.set()
                return
