"""The artifact store: job records, uploaded inputs and outputs on a filesystem root.

The records are here; the lease in each record is `g4splat_shared.leases`' and the artifacts
served from a job's folders are `g4splat_shared.artifacts`'.

Layout under `ROOT`:

    jobs/<id>/record.json   the JobRecord (the source of truth)
    jobs/<id>/.lock         fcntl lock taken by every read-modify-write of the record
    jobs/<id>/input/        the validated upload: a scene folder, or a video file
    jobs/<id>/out/          the pipeline's OUT folder
    jobs/<id>/cache/        archives built on demand (cameras.zip, renders.zip)
    staging/<tmp>/          a job being assembled; renamed to jobs/<id> in one step
    trash/                  deleted jobs, renamed out of jobs/ before removal

A job appears by renaming a complete staging folder (input and record) to `jobs/<id>`, and
disappears by renaming it to `trash/`, so readers never see half a job. Everything here is
plain files, so several API replicas and workers can share one root (a local disk or a
POSIX shared volume with working `flock`).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from g4splat_shared.artifacts import (
    ARTIFACT_ARCHIVES,
    ARTIFACT_FILES,
    ARTIFACT_NAMES,
    ArtifactFile,
    describe_artifacts,
    file_sha256,
    published_artifact,
)
from g4splat_shared.atomic import atomic_write_text
from g4splat_shared.jobs import JobRecord, is_job_id, job_id_for, utc_now

# The artifact names stay importable from here, where the API and the worker have always
# taken them; they live in `g4splat_shared.artifacts`.
__all__ = [
    "ARTIFACT_ARCHIVES",
    "ARTIFACT_FILES",
    "ARTIFACT_NAMES",
    "ArtifactFile",
    "CreateResult",
    "JobNotFound",
    "JobPage",
    "JobStore",
    "describe_artifacts",
    "file_sha256",
]


class JobNotFound(KeyError):
    """No job with this id (never created, deleted, or not a job id at all)."""


@dataclass(frozen=True)
class CreateResult:
    """What `JobStore.create` did: `created` is False when the id already existed."""

    record: JobRecord
    created: bool


@dataclass(frozen=True)
class JobPage:
    """One page of an owner's jobs, newest first, and how many the owner has in all."""

    records: list[JobRecord]
    total: int


class JobStore:
    """Job records and folders under one filesystem root.

    Args:
        root: the store's root folder (created if missing).
        clock: returns the current UTC time; `updated_at` and the leases (`now`) use it (tests
            pass a fake).
    """

    def __init__(self, root: str | os.PathLike[str], clock: Callable[[], datetime] = utc_now) -> None:
        self.root = Path(root)
        self.jobs_dir = self.root / "jobs"
        self.staging_dir = self.root / "staging"
        self.trash_dir = self.root / "trash"
        for folder in (self.jobs_dir, self.staging_dir, self.trash_dir):
            folder.mkdir(parents=True, exist_ok=True)
        self._clock = clock

    def now(self) -> datetime:
        """The store's current UTC time (its clock's)."""
        return self._clock()

    # Paths ---------------------------------------------------------------------------------

    def job_dir(self, job_id: str) -> Path:
        if not is_job_id(job_id):
            raise JobNotFound(job_id)
        return self.jobs_dir / job_id

    def record_path(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "record.json"

    def input_dir(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "input"

    def out_dir(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "out"

    def cache_dir(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "cache"

    def input_path(self, record: JobRecord) -> Path:
        """What the pipeline takes as `input_path`: the scene folder or the video file."""
        return self.job_dir(record.id) / record.input.path

    # Records -------------------------------------------------------------------------------

    def new_staging(self) -> Path:
        """A fresh empty folder to assemble a job in; put the upload under `<it>/input/`."""
        path = self.staging_dir / uuid.uuid4().hex
        path.mkdir()
        return path

    def create(self, record: JobRecord, staging: Path) -> CreateResult:
        """Publish a job: write `record` into `staging` and rename the folder to `jobs/<id>`.

        `staging` (from `new_staging`) must hold the validated `input/`. If a job with this id
        exists already (a retried keyed submission), `staging` is removed and that job is
        returned with `created=False`.
        """
        target = self.job_dir(record.id)
        atomic_write_text(staging / "record.json", record.model_dump_json(indent=2) + "\n")
        for _ in range(2):
            try:
                os.rename(staging, target)
            except OSError:
                existing = self.get(record.id)
                if existing is not None:
                    shutil.rmtree(staging, ignore_errors=True)
                    return CreateResult(record=existing, created=False)
                # A folder without a record is left over from a deleted job (a worker that
                # wrote after the delete); it holds no job, so it goes.
                self._move_to_trash(target)
                continue
            _fsync_dir(self.jobs_dir)
            return CreateResult(record=record, created=True)
        raise FileExistsError(f"cannot publish job {record.id}: {target} keeps reappearing")

    def get(self, job_id: str) -> JobRecord | None:
        """The record, or None when there is no such job."""
        try:
            text = self.record_path(job_id).read_text()
        except (JobNotFound, FileNotFoundError, NotADirectoryError):
            return None
        return JobRecord.model_validate_json(text)

    def require(self, job_id: str) -> JobRecord:
        """The record; raises `JobNotFound` when there is no such job."""
        record = self.get(job_id)
        if record is None:
            raise JobNotFound(job_id)
        return record

    def ids(self) -> list[str]:
        """Ids of every job in the store (for reconcilers), in no particular order."""
        return [p.name for p in self.jobs_dir.iterdir() if is_job_id(p.name) and (p / "record.json").exists()]

    def list(self, owner: str, limit: int = 50, offset: int = 0) -> JobPage:
        """`owner`'s jobs, newest first (ties broken by id), `limit` of them from `offset`."""
        records = [r for r in (self.get(i) for i in self.ids()) if r is not None and r.owner == owner]
        records.sort(key=lambda r: (r.created_at, r.id), reverse=True)
        return JobPage(records=records[offset : offset + limit], total=len(records))

    def update(self, job_id: str, fn: Callable[[JobRecord], JobRecord]) -> JobRecord:
        """Read-modify-write the record under the job's lock, writing atomically.

        `fn` gets the current record and returns the new one (`record.evolve(...)`); returning
        the same object writes nothing. `updated_at` is set here. An exception in `fn` leaves
        the record as it was. Raises `JobNotFound` when the job does not exist (or was
        deleted while waiting for the lock).
        """
        with self._locked(job_id):
            current = self.require(job_id)
            new = fn(current)
            if new is current:
                return current
            if new.id != current.id:
                raise ValueError(f"update of job {job_id} returned a record for job {new.id}")
            new = new.evolve(updated_at=self.now())
            atomic_write_text(self.record_path(job_id), new.model_dump_json(indent=2) + "\n")
            return new

    def delete(self, job_id: str) -> bool:
        """Remove the job's folder (record, input, outputs). False when there was no job."""
        try:
            with self._locked(job_id):
                if self.get(job_id) is None:
                    return False
                trashed = self._move_to_trash(self.job_dir(job_id))
        except JobNotFound:
            return False
        shutil.rmtree(trashed, ignore_errors=True)
        return True

    def find_idempotent(self, owner: str, idempotency_key: str) -> JobRecord | None:
        """The job an earlier submission by `owner` with this Idempotency-Key created, if any."""
        record = self.get(job_id_for(owner, idempotency_key))
        if record is None or record.owner != owner or record.idempotency_key != idempotency_key:
            return None
        return record

    def purge_staging(self, older_than_s: float) -> int:
        """Remove staging folders older than `older_than_s` (left by crashed requests)."""
        cutoff = time.time() - older_than_s
        removed = 0
        for path in self.staging_dir.iterdir():
            if path.stat().st_mtime < cutoff:
                shutil.rmtree(path, ignore_errors=True)
                removed += 1
        return removed

    def ping(self) -> bool:
        """Whether the root is there and writable (for readiness checks)."""
        try:
            with tempfile.NamedTemporaryFile(dir=self.staging_dir, prefix=".ping."):
                pass
        except OSError:
            return False
        return self.jobs_dir.is_dir()

    # Artifacts -----------------------------------------------------------------------------

    def artifact(self, record: JobRecord, name: str) -> ArtifactFile | None:
        """A published artifact of the job, or None (see `artifacts.published_artifact`)."""
        return published_artifact(record, name, self.out_dir(record.id), self.cache_dir(record.id))

    # Internals -----------------------------------------------------------------------------

    @contextmanager
    def _locked(self, job_id: str) -> Iterator[None]:
        lock_path = self.job_dir(job_id) / ".lock"
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        except (FileNotFoundError, NotADirectoryError):
            raise JobNotFound(job_id) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)

    def _move_to_trash(self, folder: Path) -> Path:
        trashed = self.trash_dir / f"{folder.name}.{uuid.uuid4().hex}"
        os.rename(folder, trashed)
        return trashed


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
