"""The lease of one attempt on a job: who holds it, keeping it alive, writing under it.

The lease lives in the job record (`JobStore.acquire_lease` and friends). This module adds
what a worker needs around it: a holder id unique to the attempt, a heartbeat that renews it,
and `guarded_update`, the only way an attempt writes to the record.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

from g4splat_shared.artifact_store import JobNotFound, JobStore
from g4splat_shared.jobs import JobRecord, Lease, utc_now

log = logging.getLogger(__name__)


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


def lease_is(lease: Lease | None, holder: str, attempt: int) -> bool:
    """Whether `lease` is the one of (holder, attempt)."""
    return lease is not None and lease.holder == holder and lease.attempt == attempt


def guarded_update(
    store: JobStore, job_id: str, holder: str, attempt: int, change: Callable[[JobRecord], JobRecord]
) -> bool:
    """Apply `change` to the record only while its lease is still (holder, attempt)'s.

    The check and the write happen under the record's lock, so a stale attempt can never
    overwrite what the attempt that took over wrote: taking over bumps the attempt number. A
    lease that expired without anyone taking over (the heartbeat was starved) is still this
    attempt's; the heartbeat renews it. Returns whether the change was applied.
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


def take_over_dead_local_holder(store: JobStore, job_id: str) -> bool:
    """Release a lease whose holder died on this host; returns whether it did."""
    record = store.get(job_id)
    lease = record.lease if record is not None else None
    if lease is None or lease.expires_at <= utc_now() or not holder_is_dead_here(lease.holder):
        return False
    log.info("job %s: lease holder %s is dead; taking over", job_id, lease.holder)
    return store.release_lease(job_id, lease.holder, lease.attempt)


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
                renewed = self.store.renew_lease(self.job_id, self.holder, self.attempt, self.ttl_s)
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
