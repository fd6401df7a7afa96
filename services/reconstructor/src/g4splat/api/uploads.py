"""Upload staging: streamed to disk, checked by the input policy, laid out as a scene folder.

An upload is many images, one zip (a scene folder, or a flat set of images), or one video.
`stage_upload` copies each uploaded stream in chunks into a staging folder, then lets
`g4splat_shared.input_policy` (the rules `g4splat run` applies too) judge it: byte and count
limits, the type of each file from its first bytes, every zip entry before anything is
extracted, every image decoded once. The video's first frame is decoded here. The result is
left in `<staging>/input/` in the scene-folder layout of ARCHITECTURE.md:

    input/images/<name>           every image, decoded once to prove it is one
    input/sparse/0/...            optional COLMAP model (zip uploads)
    input/transforms.json         optional (zip uploads)
    input/split.json              optional (zip uploads)
    input/gt/mesh.ply, gt/depth/  optional ground truth (zip uploads)
    input/video.<ext>             a video upload instead of all of the above

Anything refused raises `ApiError` (400/413/415/422; a policy refusal keeps its status, code
and message); the caller then removes the staging folder.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import zipfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path, PurePosixPath
from typing import BinaryIO, Protocol

from g4splat_shared.input_policy import (
    IMAGE_TYPE_SUFFIXES,
    VIDEO_TYPE_SUFFIXES,
    ByteBudget,
    FileType,
    InputLimits,
    InputRefused,
    check_file_count,
    check_photo,
    check_zip_entries,
    copy_limited,
    extract_entry,
    is_junk,
    open_zip,
    read_head,
    refuse_photo_format,
    sniff,
)
from g4splat_shared.jobs import InputKind, JobInput

from g4splat.api.errors import ApiError

_SPARSE_FILES = frozenset(
    f"{stem}.{ext}" for stem in ("cameras", "images", "points3D", "rigs", "frames") for ext in ("txt", "bin")
)
_UNSAFE_NAME_CHARS = re.compile(r"[^A-Za-z0-9._-]+")


class Upload(Protocol):
    """One uploaded file (FastAPI's `UploadFile` is one)."""

    filename: str | None
    file: BinaryIO


@contextmanager
def _as_api_errors() -> Iterator[None]:
    """Answer a policy refusal with the same status, code and message."""
    try:
        yield
    except InputRefused as exc:
        raise ApiError(exc.status, exc.code, exc.message) from None


def validate_video(path: Path, label: str, max_pixels: int) -> None:
    """Decode frames until the first one; raises ApiError 413/422 when there is none."""
    try:
        import av
    except ImportError as exc:
        raise RuntimeError("video uploads need PyAV: pip install 'av>=12'") from exc
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise ApiError(422, "undecodable_video", f"{label} has no video stream")
            for frame in container.decode(container.streams.video[0]):
                if frame.width * frame.height > max_pixels:
                    raise ApiError(
                        413, "image_too_large", f"{label}: frames of {frame.width}x{frame.height} exceed {max_pixels} pixels"
                    )
                return
    except (av.error.FFmpegError, OSError, ValueError, EOFError) as exc:
        raise ApiError(422, "undecodable_video", f"{label} does not decode as a video: {exc}") from None
    raise ApiError(422, "undecodable_video", f"{label} has no decodable frame")


def safe_stem(filename: str | None, fallback: str) -> str:
    """A file-name stem made of [A-Za-z0-9._-] from a client-supplied name (or `fallback`)."""
    base = (filename or "").replace("\\", "/").rsplit("/", 1)[-1]
    stem = _UNSAFE_NAME_CHARS.sub("_", PurePosixPath(base).stem).strip("._")[:100]
    return stem or fallback


def _unique(name: str, taken: set[str]) -> str:
    stem, suffix = os.path.splitext(name)
    candidate, n = name, 1
    while candidate in taken:
        n += 1
        candidate = f"{stem}_{n}{suffix}"
    taken.add(candidate)
    return candidate


def _scene_root(paths: Sequence[PurePosixPath]) -> PurePosixPath | None:
    """The folder holding `images/` (the shallowest one), or None for a flat set of images."""
    roots = set()
    for path in paths:
        if "images" in path.parts[:-1]:
            roots.add(PurePosixPath(*path.parts[: path.parts.index("images")]))
    if not roots:
        return None
    depth = min(len(r.parts) for r in roots)
    shallowest = sorted(r for r in roots if len(r.parts) == depth)
    if len(shallowest) > 1:
        names = ", ".join(f"{r.as_posix()}/images" for r in shallowest[:3])
        raise ApiError(422, "ambiguous_scene", f"the zip holds several scene folders ({names}); upload one")
    return shallowest[0]


def _scene_destination(relative: PurePosixPath) -> PurePosixPath | None:
    """Where a file of the scene folder goes inside input/, or None to leave it out."""
    parts = relative.parts
    if len(parts) >= 2 and parts[0] == "images":
        return relative
    if len(parts) == 3 and parts[:2] == ("sparse", "0") and parts[2] in _SPARSE_FILES:
        return relative
    if len(parts) == 1 and parts[0] in ("transforms.json", "split.json"):
        return relative
    if parts == ("gt", "mesh.ply") or (len(parts) == 3 and parts[:2] == ("gt", "depth") and parts[2].endswith(".npy")):
        return relative
    return None


def _check_json(path: Path, label: str) -> None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ApiError(422, "invalid_scene_file", f"{label} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ApiError(422, "invalid_scene_file", f"{label} must hold a JSON object")
    if path.name == "split.json":
        for key in ("train", "test"):
            names = doc.get(key, [])
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
                raise ApiError(422, "invalid_scene_file", f"{label}: '{key}' must be a list of image names")


def _unpack_zip(zip_path: Path, input_dir: Path, limits: InputLimits) -> JobInput:
    with open_zip(zip_path, "the upload") as zf:
        entries = {p: i for p, i in check_zip_entries(zf.infolist(), limits).items() if not is_junk(p)}
        budget = ByteBudget(limits.max_total_bytes, "unzipped scene")
        # Folder entries count too, so that an empty images/ still marks a scene folder.
        folders = [PurePosixPath(i.filename, "_") for i in zf.infolist() if i.is_dir()]
        root = _scene_root(list(entries) + [f for f in folders if not is_junk(f)])
        if root is None:
            return _unpack_flat_images(zf, entries, input_dir, limits, budget)
        images = 0
        for path, info in sorted(entries.items()):
            if not path.is_relative_to(root):
                continue
            dest = _scene_destination(path.relative_to(root))
            if dest is None:
                continue
            target = input_dir.joinpath(*dest.parts)
            label = f"zip entry {info.filename!r}"
            if dest.parts[0] == "images":
                refuse_photo_format(info.filename, label)
            extract_entry(zf, info, target, limits, budget)
            if dest.parts[0] == "images":
                check_photo(target, label, limits, name=info.filename)
                images += 1
            elif target.suffix == ".json":
                _check_json(target, label)
    if images == 0:
        raise ApiError(422, "no_images", "the scene folder in the zip has no images in images/")
    return _scene_input(input_dir, images)


def _unpack_flat_images(
    zf: zipfile.ZipFile,
    entries: dict[PurePosixPath, zipfile.ZipInfo],
    input_dir: Path,
    limits: InputLimits,
    budget: ByteBudget,
) -> JobInput:
    images_dir = input_dir / "images"
    images_dir.mkdir(parents=True, exist_ok=True)
    taken: set[str] = set()
    for index, (path, info) in enumerate(sorted(entries.items())):
        label = f"zip entry {info.filename!r}"
        refuse_photo_format(info.filename, label)
        scratch = images_dir / f".entry-{index:05d}"
        extract_entry(zf, info, scratch, limits, budget)
        kind = check_photo(scratch, label, limits, name=info.filename)
        name = _unique(safe_stem(path.name, f"image_{index:04d}") + IMAGE_TYPE_SUFFIXES[kind], taken)
        os.replace(scratch, images_dir / name)
    if not taken:
        raise ApiError(422, "no_images", "the zip holds no images")
    return _scene_input(input_dir, len(taken))


def _scene_input(input_dir: Path, images: int) -> JobInput:
    files = [p for p in input_dir.rglob("*") if p.is_file()]
    sparse = input_dir / "sparse" / "0"
    has_model = any((sparse / f"cameras.{e}").is_file() for e in ("txt", "bin")) and any(
        (sparse / f"images.{e}").is_file() for e in ("txt", "bin")
    )
    return JobInput(
        kind=InputKind.SCENE,
        path="input",
        files=len(files),
        images=images,
        bytes=sum(p.stat().st_size for p in files),
        posed=has_model or (input_dir / "transforms.json").is_file(),
    )


def stage_upload(uploads: Sequence[Upload], staging: Path, limits: InputLimits) -> JobInput:
    """Validate an upload into `<staging>/input/`; returns what was stored.

    Args:
        uploads: the uploaded files, in the order sent.
        staging: an empty folder (from `JobStore.new_staging`).
        limits: size, count and pixel limits (`Settings.upload_limits`).
    Raises:
        ApiError: 400 empty upload, 413 over a limit, 415 a type we do not take, 422 a file
            that does not decode or a zip that is unsafe or malformed. The caller removes
            `staging`.
    """
    if not uploads:
        raise ApiError(400, "empty_upload", "upload at least one file: images, one zip, or one video")
    with _as_api_errors():
        return _stage(uploads, staging, limits)


def _stage(uploads: Sequence[Upload], staging: Path, limits: InputLimits) -> JobInput:
    check_file_count(len(uploads), limits, "files uploaded")
    raw_dir = staging / "raw"
    input_dir = staging / "input"
    raw_dir.mkdir()
    input_dir.mkdir()
    budget = ByteBudget(limits.max_total_bytes, "upload")
    raw: list[tuple[Path, FileType, str]] = []
    for index, upload in enumerate(uploads):
        label = f"file {upload.filename or index!r}"
        refuse_photo_format(upload.filename or "", label)
        path = raw_dir / f"{index:05d}"
        if copy_limited(upload.file, path, limits, budget, label) == 0:
            raise ApiError(400, "empty_file", f"{label} is empty")
        kind = sniff(read_head(path))
        if kind is None:
            raise ApiError(415, "unsupported_media_type", f"{label} is not a JPEG/PNG image, a zip or a video")
        raw.append((path, kind, upload.filename or ""))

    kinds = {kind for _, kind, _ in raw}
    if kinds <= set(IMAGE_TYPE_SUFFIXES):
        result = _stage_images(raw, input_dir, limits)
    elif len(raw) == 1 and FileType.ZIP in kinds:
        result = _unpack_zip(raw[0][0], input_dir, limits)
    elif len(raw) == 1:
        path, kind, filename = raw[0]
        validate_video(path, f"file {filename!r}", limits.max_image_pixels)
        target = input_dir / f"video{VIDEO_TYPE_SUFFIXES[kind]}"
        os.replace(path, target)
        result = JobInput(
            kind=InputKind.VIDEO, path=f"input/{target.name}", files=1, images=0, bytes=target.stat().st_size, posed=False
        )
    else:
        raise ApiError(422, "mixed_upload", "upload either images, or one zip, or one video, not a mix")
    shutil.rmtree(raw_dir)
    return result


def _stage_images(raw: list[tuple[Path, FileType, str]], input_dir: Path, limits: InputLimits) -> JobInput:
    images_dir = input_dir / "images"
    images_dir.mkdir()
    taken: set[str] = set()
    for index, (path, _, filename) in enumerate(raw):
        kind = check_photo(path, f"file {filename!r}", limits, name=filename)
        name = _unique(safe_stem(filename, f"image_{index:04d}") + IMAGE_TYPE_SUFFIXES[kind], taken)
        os.replace(path, images_dir / name)
    return _scene_input(input_dir, len(taken))
