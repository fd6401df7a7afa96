"""A job's artifacts: the output files it publishes and the archives built from its folders.

Files are served as the worker listed them (`describe_artifacts`, with size and SHA-256);
archives are zipped on first request with fixed timestamps, so that their bytes (and ETags)
depend only on the files they hold, and cached until their folder changes.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path

from g4splat_shared.atomic import atomic_write_json, atomic_write_with
from g4splat_shared.jobs import ArtifactRef, JobRecord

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


def published_artifact(record: JobRecord, name: str, out_dir: Path, cache_dir: Path) -> ArtifactFile | None:
    """A published artifact of the job `record`, or None when it has none by that name.

    Files count once the worker has listed them in `record.artifacts`; archives
    (`ARTIFACT_ARCHIVES`) are built from their folder of `out_dir` (the job's OUT) on first
    request and cached in `cache_dir` until that folder changes.
    """
    if name in ARTIFACT_ARCHIVES:
        return _archive(out_dir, cache_dir, name)
    for ref in record.artifacts:
        if ref.name == name and name in ARTIFACT_FILES:
            path = out_dir / name
            if path.is_file():
                return ArtifactFile(path=path, size=path.stat().st_size, sha256=ref.sha256)
    return None


def _archive(out_dir: Path, cache_dir: Path, name: str) -> ArtifactFile | None:
    folder = out_dir / ARTIFACT_ARCHIVES[name]
    if not folder.is_dir():
        return None
    files = _files_under(folder)
    fingerprint = _folder_fingerprint(folder, files)
    target = cache_dir / name
    sidecar = target.with_name(f"{name}.json")
    if target.is_file() and sidecar.is_file():
        meta = json.loads(sidecar.read_text())
        if meta.get("fingerprint") == fingerprint and meta.get("size") == target.stat().st_size:
            return ArtifactFile(path=target, size=meta["size"], sha256=meta["sha256"])
    atomic_write_with(target, lambda tmp: write_deterministic_zip(folder, files, Path(tmp)))
    built = ArtifactFile(path=target, size=target.stat().st_size, sha256=file_sha256(target))
    atomic_write_json(sidecar, {"fingerprint": fingerprint, "size": built.size, "sha256": built.sha256})
    return built
