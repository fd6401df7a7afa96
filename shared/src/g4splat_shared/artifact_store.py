"""The artifact store: job records, uploaded inputs and outputs on a filesystem root.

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
import hashlib
import json
import os
import shutil
import tempfile
import time
import uuid
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

from g4splat_shared.atomic import atomic_write_json, atomic_write_text, atomic_write_with
from g4splat_shared.jobs import ArtifactRef, JobRecord, JobStatus, Lease, is_job_id, job_id_for, utc_now

# Output files a job publishes as they are, in the order clients usually want them.
ARTIFACT_FILES: tuple[str, ...] = (
    "mesh.glb",
    "mesh.ply",
    "mesh.obj",
    "splats.ply",
    "splats_3dgs.ply",
    "planes.json",
    "metrics.json",
    "report.html",
)
# Archives built on demand from a folder of OUT: name -> folder.
ARTIFACT_ARCHIVES: dict[str, str] = {"cameras.zip": "cameras", "renders.zip": "renders"}
ARTIFACT_NAMES: tuple[str, ...] = ARTIFACT_FILES + tuple(ARTIFACT_ARCHIVES)

_CHUNK = 1 << 20
# Zip entries carry this timestamp so that an archive's bytes (and its ETag) depend only on
# the files it holds.
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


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


@dataclass(frozen=True)
class ArtifactFile:
    """An artifact ready to serve: where it is, its size in bytes and its SHA-256 (hex)."""

    path: Path
    size: int
    sha256: str


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's content, lowercase hex, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def describe_artifacts(out_dir: Path) -> list[ArtifactRef]:
    """The `ARTIFACT_FILES` present in `out_dir`, with size and SHA-256: what a worker publishes."""
    refs = []
    for name in ARTIFACT_FILES:
        path = out_dir / name
        if path.is_file():
            refs.append(ArtifactRef(name=name, size=path.stat().st_size, sha256=file_sha256(path)))
    return refs


def _files_under(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file() and not p.name.startswith("."))


def _folder_fingerprint(folder: Path, files: list[Path]) -> str:
    digest = hashlib.sha256()
    for path in files:
        stat = path.stat()
        digest.update(f"{path.relative_to(folder).as_posix()}\0{stat.st_size}\0{stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def write_deterministic_zip(folder: Path, files: list[Path], target: Path) -> None:
    """Zip `files` (paths under `folder`) into `target` with fixed timestamps, sorted, deflated."""
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for path in files:
            info = zipfile.ZipInfo(path.relative_to(folder).as_posix(), date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with open(path, "rb") as src, zf.open(info, "w") as dst:
                shutil.copyfileobj(src, dst, _CHUNK)


class JobStore:
    """Job records and folders under one filesystem root.

    Args:
        root: the store's root folder (created if missing).
        clock: returns the current UTC time; leases and `updated_at` use it (tests pass a fake).
    """

    def __init__(self, root: str | os.PathLike[str], clock: Callable[[], datetime] = utc_now) -> None:
        self.root = Path(root)
        self.jobs_dir = self.root / "jobs"
        self.staging_dir = self.root / "staging"
        self.trash_dir = self.root / "trash"
        for folder in (self.jobs_dir, self.staging_dir, self.trash_dir):
            folder.mkdir(parents=True, exist_ok=True)
        self._clock = clock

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
            new = new.evolve(updated_at=self._clock())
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

    # Leases --------------------------------------------------------------------------------

    def acquire_lease(self, job_id: str, holder: str, ttl_s: float) -> int | None:
        """Claim the job for one worker attempt; returns the attempt number, or None.

        Refuses (None) while another holder's lease is unexpired, and for terminal jobs. On
        success the record gets a new lease, `attempts` incremented and status `running`, in
        one locked write, so a cancel can never slip between the claim and the status change.
        A job with `cancel_requested` is still granted: the worker should finish it as
        canceled. Raises `JobNotFound` when there is no such job.
        """
        granted: list[int] = []

        def claim(record: JobRecord) -> JobRecord:
            now = self._clock()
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

        self.update(job_id, claim)
        return granted[0] if granted else None

    def renew_lease(self, job_id: str, holder: str, attempt: int, ttl_s: float) -> bool:
        """Extend `holder`'s lease for `attempt` by `ttl_s` from now; False if it is not theirs.

        A lease past its expiry that nobody has taken over is still renewed.
        """
        renewed: list[bool] = []

        def extend(record: JobRecord) -> JobRecord:
            if not _lease_matches(record.lease, holder, attempt):
                return record
            renewed.append(True)
            expires_at = self._clock() + timedelta(seconds=ttl_s)
            return record.evolve(lease=Lease(holder=holder, attempt=attempt, expires_at=expires_at))

        try:
            self.update(job_id, extend)
        except JobNotFound:
            return False
        return bool(renewed)

    def release_lease(self, job_id: str, holder: str, attempt: int) -> bool:
        """Drop `holder`'s lease for `attempt`; False if it was not theirs (or the job is gone)."""
        released: list[bool] = []

        def drop(record: JobRecord) -> JobRecord:
            if not _lease_matches(record.lease, holder, attempt):
                return record
            released.append(True)
            return record.evolve(lease=None)

        try:
            self.update(job_id, drop)
        except JobNotFound:
            return False
        return bool(released)

    def holds_lease(self, job_id: str, holder: str, attempt: int) -> bool:
        """Whether `holder` holds an unexpired lease on the job for `attempt`."""
        record = self.get(job_id)
        if record is None or not _lease_matches(record.lease, holder, attempt):
            return False
        return record.lease.expires_at > self._clock()

    # Artifacts -----------------------------------------------------------------------------

    def artifact(self, record: JobRecord, name: str) -> ArtifactFile | None:
        """A published artifact of the job, or None when it has none by that name.

        Files count once the worker has listed them in `record.artifacts`; archives
        (`ARTIFACT_ARCHIVES`) are built from their OUT folder on first request and cached
        until that folder changes.
        """
        if name in ARTIFACT_ARCHIVES:
            return self._archive(record.id, name)
        for ref in record.artifacts:
            if ref.name == name and name in ARTIFACT_FILES:
                path = self.out_dir(record.id) / name
                if path.is_file():
                    return ArtifactFile(path=path, size=path.stat().st_size, sha256=ref.sha256)
        return None

    def _archive(self, job_id: str, name: str) -> ArtifactFile | None:
        folder = self.out_dir(job_id) / ARTIFACT_ARCHIVES[name]
        if not folder.is_dir():
            return None
        files = _files_under(folder)
        fingerprint = _folder_fingerprint(folder, files)
        target = self.cache_dir(job_id) / name
        sidecar = target.with_name(f"{name}.json")
        if target.is_file() and sidecar.is_file():
            meta = json.loads(sidecar.read_text())
            if meta.get("fingerprint") == fingerprint and meta.get("size") == target.stat().st_size:
                return ArtifactFile(path=target, size=meta["size"], sha256=meta["sha256"])
        atomic_write_with(target, lambda tmp: write_deterministic_zip(folder, files, Path(tmp)))
        built = ArtifactFile(path=target, size=target.stat().st_size, sha256=file_sha256(target))
        atomic_write_json(sidecar, {"fingerprint": fingerprint, "size": built.size, "sha256": built.sha256})
        return built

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


def _lease_matches(lease: Lease | None, holder: str, attempt: int) -> bool:
    return lease is not None and lease.holder == holder and lease.attempt == attempt


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
