"""Upload validation: streamed to disk, typed by content, decoded, laid out as a scene folder.

An upload is many images, one zip (a scene folder, or a flat set of images), or one video.
`stage_upload` copies each uploaded stream in chunks into a staging folder (counting bytes
against the limits), decides each file's type from its first bytes, decodes every image (and
the video's first frame), unpacks zips after checking every entry, and leaves the result in
`<staging>/input/` in the scene-folder layout of ARCHITECTURE.md:

    input/images/<name>           every image, decoded once to prove it is one
    input/sparse/0/...            optional COLMAP model (zip uploads)
    input/transforms.json         optional (zip uploads)
    input/split.json              optional (zip uploads)
    input/gt/mesh.ply, gt/depth/  optional ground truth (zip uploads)
    input/video.<ext>             a video upload instead of all of the above

Anything refused raises `ApiError` (400/413/415/422); the caller then removes the staging folder.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import warnings
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path, PurePosixPath
from typing import BinaryIO, Protocol

from g4splat_shared.jobs import InputKind, JobInput
from PIL import Image

from g4splat.api.errors import ApiError
from g4splat.core.settings import Settings

_CHUNK = 1 << 20
# Entries smaller than this are not judged by their compression ratio: a few kilobytes of
# zeros compress 300:1 and are harmless; a bomb has to be large to hurt.
_RATIO_FLOOR_BYTES = 1 << 20
_SPARSE_FILES = frozenset(
    f"{stem}.{ext}" for stem in ("cameras", "images", "points3D", "rigs", "frames") for ext in ("txt", "bin")
)
_JUNK_PARTS = frozenset({"__MACOSX", "Thumbs.db", "desktop.ini"})
_UNSAFE_NAME_CHARS = re.compile(r"[^A-Za-z0-9._-]+")


class FileType(str, Enum):
    """File types an upload may contain, decided from the first bytes."""

    JPEG = "jpeg"
    PNG = "png"
    ZIP = "zip"
    MP4 = "mp4"
    MOV = "mov"
    MATROSKA = "matroska"
    AVI = "avi"


IMAGE_SUFFIXES = {FileType.JPEG: ".jpg", FileType.PNG: ".png"}
VIDEO_SUFFIXES = {FileType.MP4: ".mp4", FileType.MOV: ".mov", FileType.MATROSKA: ".mkv", FileType.AVI: ".avi"}
_PIL_FORMATS = {"JPEG": FileType.JPEG, "PNG": FileType.PNG}


def sniff(head: bytes) -> FileType | None:
    """The type of a file from its first (at least 12) bytes; None when it is none we take."""
    if head.startswith(b"\xff\xd8\xff"):
        return FileType.JPEG
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return FileType.PNG
    if head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        return FileType.ZIP
    if head[4:8] == b"ftyp":
        return FileType.MOV if head[8:12] == b"qt  " else FileType.MP4
    if head[4:8] in (b"moov", b"mdat", b"wide", b"free"):
        return FileType.MOV
    if head.startswith(b"\x1a\x45\xdf\xa3"):
        return FileType.MATROSKA
    if head.startswith(b"RIFF") and head[8:12] == b"AVI ":
        return FileType.AVI
    return None


@dataclass(frozen=True)
class UploadLimits:
    """Limits on one upload (see `Settings` for their meaning and defaults)."""

    max_file_bytes: int
    max_total_bytes: int
    max_files: int
    max_image_pixels: int
    max_zip_ratio: float

    @classmethod
    def from_settings(cls, settings: Settings) -> UploadLimits:
        return cls(
            max_file_bytes=settings.max_file_bytes,
            max_total_bytes=settings.max_total_bytes,
            max_files=settings.max_files,
            max_image_pixels=settings.max_image_pixels,
            max_zip_ratio=settings.max_zip_ratio,
        )


class Upload(Protocol):
    """One uploaded file (FastAPI's `UploadFile` is one)."""

    filename: str | None
    file: BinaryIO


@dataclass
class _Budget:
    """Bytes left for the whole upload (or the whole unzipped scene)."""

    left: int
    what: str

    def take(self, n: int) -> None:
        self.left -= n
        if self.left < 0:
            raise ApiError(413, "upload_too_large", f"the {self.what} is larger than the server's limit")


def _copy_stream(src: BinaryIO, dst: Path, limits: UploadLimits, budget: _Budget, label: str) -> int:
    size = 0
    with open(dst, "wb") as out:
        while chunk := src.read(_CHUNK):
            size += len(chunk)
            if size > limits.max_file_bytes:
                raise ApiError(413, "file_too_large", f"{label} is larger than {limits.max_file_bytes} bytes")
            budget.take(len(chunk))
            out.write(chunk)
    return size


def _read_head(path: Path) -> bytes:
    with open(path, "rb") as fh:
        return fh.read(16)


def validate_image(path: Path, label: str, max_pixels: int) -> FileType:
    """Decode the image fully; returns its type. Raises ApiError 413/415/422."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                kind = _PIL_FORMATS.get(im.format or "")
                if kind is None:
                    raise ApiError(415, "unsupported_media_type", f"{label}: {im.format} images are not accepted (JPEG or PNG)")
                width, height = im.size
                if width * height > max_pixels:
                    raise ApiError(
                        413, "image_too_large", f"{label} has {width}x{height} pixels, more than {max_pixels}"
                    )
                im.verify()
            with Image.open(path) as im:
                im.load()
    except Image.DecompressionBombError:
        raise ApiError(413, "image_too_large", f"{label} has more pixels than the server accepts") from None
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        raise ApiError(422, "corrupt_image", f"{label} does not decode as an image: {exc}") from None
    return kind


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


def _is_junk(path: PurePosixPath) -> bool:
    return any(part in _JUNK_PARTS or part.startswith(".") for part in path.parts)


def _safe_entry_path(info: zipfile.ZipInfo) -> PurePosixPath:
    name = info.filename
    mode = info.external_attr >> 16
    unsafe = (
        "\x00" in name
        or "\\" in name
        or name.startswith("/")
        or re.match(r"^[A-Za-z]:", name) is not None
        or ".." in PurePosixPath(name).parts
        or stat.S_ISLNK(mode)
        or (stat.S_IFMT(mode) != 0 and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)))
    )
    if unsafe:
        raise ApiError(422, "unsafe_zip_entry", f"zip entry {name!r} is a link or points outside the archive")
    return PurePosixPath(name)


def check_zip_entries(infos: Sequence[zipfile.ZipInfo], limits: UploadLimits) -> dict[PurePosixPath, zipfile.ZipInfo]:
    """Refuse an archive before extracting anything; returns its regular files by path.

    Refused: absolute paths, `..`, backslashes, drive letters, links and device entries (422
    unsafe_zip_entry), duplicate names (422), encrypted entries (422), more entries than
    `max_files` (413), entries or a total beyond the size limits (413), and a compression
    ratio above `max_zip_ratio`, per entry or overall (413 zip_bomb).
    """
    if len(infos) > limits.max_files:
        raise ApiError(413, "too_many_files", f"the zip holds {len(infos)} entries, more than {limits.max_files}")
    files: dict[PurePosixPath, zipfile.ZipInfo] = {}
    declared = compressed = 0
    for info in infos:
        path = _safe_entry_path(info)
        if info.is_dir():
            continue
        if path in files:
            raise ApiError(422, "unsafe_zip_entry", f"zip entry {info.filename!r} appears twice")
        if info.flag_bits & 0x1:
            raise ApiError(422, "encrypted_zip", f"zip entry {info.filename!r} is encrypted")
        if info.file_size > limits.max_file_bytes:
            raise ApiError(413, "file_too_large", f"zip entry {info.filename!r} is larger than {limits.max_file_bytes} bytes")
        if info.file_size > _RATIO_FLOOR_BYTES and info.file_size > limits.max_zip_ratio * max(info.compress_size, 1):
            raise ApiError(413, "zip_bomb", f"zip entry {info.filename!r} expands more than {limits.max_zip_ratio:g} times")
        declared += info.file_size
        compressed += info.compress_size
        files[path] = info
    if declared > limits.max_total_bytes:
        raise ApiError(413, "upload_too_large", "the unzipped scene is larger than the server's limit")
    if declared > _RATIO_FLOOR_BYTES and declared > limits.max_zip_ratio * max(compressed, 1):
        raise ApiError(413, "zip_bomb", f"the zip expands more than {limits.max_zip_ratio:g} times")
    return files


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


def _require_image(path: Path, label: str, limits: UploadLimits) -> FileType:
    if sniff(_read_head(path)) not in IMAGE_SUFFIXES:
        raise ApiError(415, "unsupported_media_type", f"{label} is not a JPEG or PNG image")
    return validate_image(path, label, limits.max_image_pixels)


def _extract(zf: zipfile.ZipFile, info: zipfile.ZipInfo, dst: Path, limits: UploadLimits, budget: _Budget) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        with zf.open(info) as src:
            _copy_stream(src, dst, limits, budget, f"zip entry {info.filename!r}")
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        raise ApiError(422, "corrupt_zip", f"zip entry {info.filename!r} is damaged: {exc}") from None
    except NotImplementedError as exc:
        raise ApiError(422, "unsupported_zip", f"zip entry {info.filename!r}: {exc}") from None


def _unpack_zip(zip_path: Path, input_dir: Path, limits: UploadLimits) -> JobInput:
    try:
        zf = zipfile.ZipFile(zip_path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ApiError(422, "corrupt_zip", f"the upload does not open as a zip: {exc}") from None
    with zf:
        entries = {p: i for p, i in check_zip_entries(zf.infolist(), limits).items() if not _is_junk(p)}
        budget = _Budget(limits.max_total_bytes, "unzipped scene")
        # Folder entries count too, so that an empty images/ still marks a scene folder.
        folders = [PurePosixPath(i.filename, "_") for i in zf.infolist() if i.is_dir()]
        root = _scene_root(list(entries) + [f for f in folders if not _is_junk(f)])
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
            _extract(zf, info, target, limits, budget)
            if dest.parts[0] == "images":
                _require_image(target, f"zip entry {info.filename!r}", limits)
                images += 1
            elif target.suffix == ".json":
                _check_json(target, f"zip entry {info.filename!r}")
    if images == 0:
        raise ApiError(422, "no_images", "the scene folder in the zip has no images in images/")
    return _scene_input(input_dir, images)


def _unpack_flat_images(
    zf: zipfile.ZipFile,
    entries: dict[PurePosixPath, zipfile.ZipInfo],
    input_dir: Path,
    limits: UploadLimits,
    budget: _Budget,
) -> JobInput:
    images_dir = input_dir / "images"
    images_dir.mkdir(parents=True, exist_ok=True)
    taken: set[str] = set()
    for index, (path, info) in enumerate(sorted(entries.items())):
        label = f"zip entry {info.filename!r}"
        scratch = images_dir / f".entry-{index:05d}"
        _extract(zf, info, scratch, limits, budget)
        kind = _require_image(scratch, label, limits)
        name = _unique(safe_stem(path.name, f"image_{index:04d}") + IMAGE_SUFFIXES[kind], taken)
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


def stage_upload(uploads: Sequence[Upload], staging: Path, limits: UploadLimits) -> JobInput:
    """Validate an upload into `<staging>/input/`; returns what was stored.

    Args:
        uploads: the uploaded files, in the order sent.
        staging: an empty folder (from `JobStore.new_staging`).
        limits: size, count and pixel limits.
    Raises:
        ApiError: 400 empty upload, 413 over a limit, 415 a type we do not take, 422 a file
            that does not decode or a zip that is unsafe or malformed. The caller removes
            `staging`.
    """
    if not uploads:
        raise ApiError(400, "empty_upload", "upload at least one file: images, one zip, or one video")
    if len(uploads) > limits.max_files:
        raise ApiError(413, "too_many_files", f"{len(uploads)} files uploaded, more than {limits.max_files}")
    raw_dir = staging / "raw"
    input_dir = staging / "input"
    raw_dir.mkdir()
    input_dir.mkdir()
    budget = _Budget(limits.max_total_bytes, "upload")
    raw: list[tuple[Path, FileType, str]] = []
    for index, upload in enumerate(uploads):
        label = f"file {upload.filename or index!r}"
        path = raw_dir / f"{index:05d}"
        if _copy_stream(upload.file, path, limits, budget, label) == 0:
            raise ApiError(400, "empty_file", f"{label} is empty")
        kind = sniff(_read_head(path))
        if kind is None:
            raise ApiError(415, "unsupported_media_type", f"{label} is not a JPEG/PNG image, a zip or a video")
        raw.append((path, kind, upload.filename or ""))

    kinds = {kind for _, kind, _ in raw}
    if kinds <= set(IMAGE_SUFFIXES):
        result = _stage_images(raw, input_dir, limits)
    elif len(raw) == 1 and FileType.ZIP in kinds:
        result = _unpack_zip(raw[0][0], input_dir, limits)
    elif len(raw) == 1:
        path, kind, filename = raw[0]
        validate_video(path, f"file {filename!r}", limits.max_image_pixels)
        target = input_dir / f"video{VIDEO_SUFFIXES[kind]}"
        os.replace(path, target)
        result = JobInput(
            kind=InputKind.VIDEO, path=f"input/{target.name}", files=1, images=0, bytes=target.stat().st_size, posed=False
        )
    else:
        raise ApiError(422, "mixed_upload", "upload either images, or one zip, or one video, not a mix")
    shutil.rmtree(raw_dir)
    return result


def _stage_images(raw: list[tuple[Path, FileType, str]], input_dir: Path, limits: UploadLimits) -> JobInput:
    images_dir = input_dir / "images"
    images_dir.mkdir()
    taken: set[str] = set()
    for index, (path, _, filename) in enumerate(raw):
        kind = validate_image(path, f"file {filename!r}", limits.max_image_pixels)
        name = _unique(safe_stem(filename, f"image_{index:04d}") + IMAGE_SUFFIXES[kind], taken)
        os.replace(path, images_dir / name)
    return _scene_input(input_dir, len(taken))
