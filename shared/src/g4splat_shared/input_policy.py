"""What a job's input may contain: one policy for `g4splat run` (ingest) and for the API (uploads).

Where the two used to disagree, the stricter rule won (it is the safer one):
- Photos are JPEG or PNG, as the scene folder contract says; WebP, BMP, TIFF, GIF and HEIC are
  refused with a hint to convert them (`unsupported_media_type`), not silently converted.
- A zip entry that is a link, a device, an absolute path, a drive letter, a backslash path or
  one with `..` is refused (`unsafe_zip_entry`), as are duplicate names and encrypted entries,
  more entries than `max_files`, entries or totals above the size limits and compression
  ratios above `max_zip_ratio` (`zip_bomb`). Nothing is extracted before every entry passed.
- System clutter (`__MACOSX/`, dot files, `Thumbs.db`, `desktop.ini`) is skipped by both.
- Every photo is decoded once before it is accepted (`check_photo`): an empty one is refused
  (`empty_file`), one that is not JPEG or PNG by content (`unsupported_media_type`), a corrupt
  one (`corrupt_image`), one above `max_image_pixels` or `max_file_bytes` too (`image_too_large`,
  `file_too_large`); a photo set of more than `max_files` photos is refused (`too_many_files`),
  one without photos too (`no_images`).
- Zip entries are extracted with the bytes actually written counted (`extract_entry`): a zip
  whose sizes lie is stopped at the limits (`file_too_large`, `upload_too_large`).

Refusals raise `InputRefused` with a stable code, the HTTP status the API answers with, and a
one-line message; the CLI prints the message and exits non-zero.
"""

from __future__ import annotations

import re
import stat
import warnings
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path, PurePosixPath
from typing import IO

from PIL import Image


class InputRefused(Exception):
    """An input the policy refuses.

    Attributes:
        status: the HTTP status of the refusal (413 over a limit, 415 a type not taken, 422
            content that is unsafe or does not decode).
        code: stable machine-readable reason, e.g. 'unsafe_zip_entry'.
        message: one line for people.
    """

    def __init__(self, status: int, code: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.code = code
        self.message = message


class FileType(str, Enum):
    """File types an input may contain, decided from their first bytes."""

    JPEG = "jpeg"
    PNG = "png"
    ZIP = "zip"
    MP4 = "mp4"
    MOV = "mov"
    MATROSKA = "matroska"
    AVI = "avi"


IMAGE_TYPE_SUFFIXES = {FileType.JPEG: ".jpg", FileType.PNG: ".png"}
"""The photo types accepted, with the suffix a photo of that type is stored under."""
VIDEO_TYPE_SUFFIXES = {FileType.MP4: ".mp4", FileType.MOV: ".mov", FileType.MATROSKA: ".mkv", FileType.AVI: ".avi"}
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")
"""Suffixes (lower case) of the photos accepted."""
REFUSED_PHOTO_SUFFIXES = (".webp", ".bmp", ".tif", ".tiff", ".gif", ".heic", ".heif")
"""Suffixes of photo formats recognised and refused (convert them to JPEG or PNG)."""
VIDEO_SUFFIXES = (".mp4", ".mov", ".webm", ".mkv", ".avi", ".m4v")
"""Suffixes (lower case) of the videos accepted (their content is decoded before use)."""
JUNK_NAMES = frozenset({"__MACOSX", "Thumbs.db", "desktop.ini"})
"""Names of system clutter that is never input; hidden (dot) files are clutter too."""

_PIL_FORMATS = {"JPEG": FileType.JPEG, "PNG": FileType.PNG}
_CHUNK = 1 << 20


@dataclass(frozen=True)
class InputLimits:
    """Limits on one input (the API's settings and the ingest config give them).

    Attributes:
        max_files: most files in one upload, entries in one zip or photos in one photo set.
        max_file_bytes: largest single file (upload, zip entry or photo), bytes.
        max_total_bytes: largest upload in all, and largest unzipped archive, bytes.
        max_image_pixels: most pixels (width x height) of one photo.
        max_zip_ratio: largest uncompressed/compressed size ratio of a zip (entry or whole).
    """

    max_files: int
    max_file_bytes: int
    max_total_bytes: int
    max_image_pixels: int
    max_zip_ratio: float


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


def read_head(path: Path) -> bytes:
    """The first 16 bytes of `path` (what `sniff` looks at)."""
    with open(path, "rb") as fh:
        return fh.read(16)


def is_junk_name(name: str) -> bool:
    """Whether one path component is system clutter (dot files, `__MACOSX`, ...)."""
    return name.startswith(".") or name in JUNK_NAMES


def is_junk(path: PurePosixPath) -> bool:
    """Whether any component of `path` is system clutter."""
    return any(is_junk_name(part) for part in path.parts)


def refuse_photo_format(name: str, label: str | None = None) -> None:
    """Refuse a file by the suffix of its `name` when it is a photo format we recognise and do
    not take (whatever its content: the name says what the user meant it to be).

    Raises:
        InputRefused: 415 unsupported_media_type for WebP, BMP, TIFF, GIF or HEIC files.
    """
    suffix = PurePosixPath(name.replace("\\", "/")).suffix.lower()
    if suffix in REFUSED_PHOTO_SUFFIXES:
        raise InputRefused(
            415,
            "unsupported_media_type",
            f"{label or name}: {suffix[1:].upper()} photos are not accepted; convert them to JPEG or PNG",
        )


def check_file_count(count: int, limits: InputLimits, what: str) -> None:
    """Refuse more than `max_files` files; `what` names them ('files uploaded', 'photos in x').

    Raises:
        InputRefused: 413 too_many_files.
    """
    if count > limits.max_files:
        raise InputRefused(413, "too_many_files", f"{count} {what}, more than {limits.max_files}")


def check_photo(path: Path, label: str, limits: InputLimits, name: str | None = None) -> FileType:
    """Everything a photo file must pass before it is accepted; returns its type.

    Args:
        path: the file on disk.
        label: how messages name it, e.g. "file 'a.png'".
        limits: `max_file_bytes` and `max_image_pixels` apply.
        name: the name the user gave it (its suffix is judged); `path`'s name when None.
    Raises:
        InputRefused: 400 empty_file, 413 file_too_large or image_too_large, 415
            unsupported_media_type (a refused format by name, or not JPEG/PNG by content), 422
            corrupt_image.
    """
    refuse_photo_format(name or path.name, label)
    size = path.stat().st_size
    if size == 0:
        raise InputRefused(400, "empty_file", f"{label} is empty")
    if size > limits.max_file_bytes:
        raise InputRefused(413, "file_too_large", f"{label} is larger than {limits.max_file_bytes} bytes")
    if sniff(read_head(path)) not in IMAGE_TYPE_SUFFIXES:
        raise InputRefused(415, "unsupported_media_type", f"{label} is not a JPEG or PNG image")
    return validate_image(path, label, limits.max_image_pixels)


def validate_image(path: Path, label: str, max_pixels: int) -> FileType:
    """Decode the image at `path` fully; returns its type.

    Raises:
        InputRefused: 415 not JPEG or PNG, 413 more than `max_pixels` pixels, 422 it does not
            decode.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                kind = _PIL_FORMATS.get(im.format or "")
                if kind is None:
                    raise InputRefused(
                        415, "unsupported_media_type", f"{label}: {im.format} images are not accepted (JPEG or PNG)"
                    )
                width, height = im.size
                if width * height > max_pixels:
                    raise InputRefused(
                        413, "image_too_large", f"{label} has {width}x{height} pixels, more than {max_pixels}"
                    )
                im.verify()
            with Image.open(path) as im:
                im.load()
    except Image.DecompressionBombError:
        raise InputRefused(413, "image_too_large", f"{label} has more pixels than the server accepts") from None
    except (OSError, SyntaxError, ValueError, EOFError) as exc:
        raise InputRefused(422, "corrupt_image", f"{label} does not decode as an image: {exc}") from None
    return kind


# Entries smaller than this are not judged by their compression ratio: a few kilobytes of
# zeros compress 300:1 and are harmless; a bomb has to be large to hurt.
_RATIO_FLOOR_BYTES = 1 << 20
_DRIVE_LETTER = re.compile(r"^[A-Za-z]:")


def safe_entry_path(info: zipfile.ZipInfo) -> PurePosixPath:
    """The entry's path inside the archive.

    Raises:
        InputRefused: 422 unsafe_zip_entry for links, devices, absolute or drive-letter paths,
            backslashes, NUL bytes and `..`.
    """
    name = info.filename
    mode = info.external_attr >> 16
    unsafe = (
        "\x00" in name
        or "\\" in name
        or name.startswith("/")
        or _DRIVE_LETTER.match(name) is not None
        or ".." in PurePosixPath(name).parts
        or stat.S_ISLNK(mode)
        or (stat.S_IFMT(mode) != 0 and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)))
    )
    if unsafe:
        raise InputRefused(422, "unsafe_zip_entry", f"zip entry {name!r} is a link or points outside the archive")
    return PurePosixPath(name)


def check_zip_entries(infos: Sequence[zipfile.ZipInfo], limits: InputLimits) -> dict[PurePosixPath, zipfile.ZipInfo]:
    """Refuse an archive before extracting anything; returns its regular files by path
    (clutter included: callers skip `is_junk` paths).

    Raises:
        InputRefused: 422 unsafe_zip_entry (see `safe_entry_path`, and duplicate names), 422
            encrypted_zip, 413 too_many_files, 413 file_too_large or upload_too_large, 413
            zip_bomb (an entry, or the whole archive, expands more than `max_zip_ratio` times).
    """
    if len(infos) > limits.max_files:
        raise InputRefused(413, "too_many_files", f"the zip holds {len(infos)} entries, more than {limits.max_files}")
    files: dict[PurePosixPath, zipfile.ZipInfo] = {}
    declared = compressed = 0
    for info in infos:
        path = safe_entry_path(info)
        if info.is_dir():
            continue
        if path in files:
            raise InputRefused(422, "unsafe_zip_entry", f"zip entry {info.filename!r} appears twice")
        if info.flag_bits & 0x1:
            raise InputRefused(422, "encrypted_zip", f"zip entry {info.filename!r} is encrypted")
        if info.file_size > limits.max_file_bytes:
            raise InputRefused(
                413, "file_too_large", f"zip entry {info.filename!r} is larger than {limits.max_file_bytes} bytes"
            )
        if info.file_size > _RATIO_FLOOR_BYTES and info.file_size > limits.max_zip_ratio * max(info.compress_size, 1):
            raise InputRefused(
                413, "zip_bomb", f"zip entry {info.filename!r} expands more than {limits.max_zip_ratio:g} times"
            )
        declared += info.file_size
        compressed += info.compress_size
        files[path] = info
    if declared > limits.max_total_bytes:
        raise InputRefused(413, "upload_too_large", f"the unzipped archive is larger than {limits.max_total_bytes} bytes")
    if declared > _RATIO_FLOOR_BYTES and declared > limits.max_zip_ratio * max(compressed, 1):
        raise InputRefused(413, "zip_bomb", f"the zip expands more than {limits.max_zip_ratio:g} times")
    return files


@dataclass
class ByteBudget:
    """Bytes left for a whole upload or a whole unzipped archive (`what` names it in messages)."""

    left: int
    what: str

    def take(self, n: int) -> None:
        """Spend `n` bytes. Raises InputRefused 413 upload_too_large when none are left."""
        self.left -= n
        if self.left < 0:
            raise InputRefused(413, "upload_too_large", f"the {self.what} is larger than the limit")


def copy_limited(src: IO[bytes], dst: Path, limits: InputLimits, budget: ByteBudget, label: str) -> int:
    """Copy `src` into the new file `dst` in chunks, counting what is written; returns its size.

    Raises:
        InputRefused: 413 file_too_large (over `max_file_bytes`), 413 upload_too_large (over
            `budget`). `dst` is left behind partly written; the caller removes its folder.
    """
    size = 0
    with open(dst, "wb") as out:
        while chunk := src.read(_CHUNK):
            size += len(chunk)
            if size > limits.max_file_bytes:
                raise InputRefused(413, "file_too_large", f"{label} is larger than {limits.max_file_bytes} bytes")
            budget.take(len(chunk))
            out.write(chunk)
    return size


def open_zip(path: Path, label: str) -> zipfile.ZipFile:
    """Open the zip at `path`. Raises InputRefused 422 corrupt_zip when it does not open as one."""
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputRefused(422, "corrupt_zip", f"{label} does not open as a zip: {exc}") from None


def extract_entry(
    zf: zipfile.ZipFile, info: zipfile.ZipInfo, dst: Path, limits: InputLimits, budget: ByteBudget
) -> None:
    """Extract one entry (passed by `check_zip_entries`) to `dst`, counting the bytes written.

    Raises:
        InputRefused: 413 as `copy_limited`, 422 corrupt_zip (a damaged entry), 422
            unsupported_zip (a compression method zipfile lacks).
    """
    dst.parent.mkdir(parents=True, exist_ok=True)
    label = f"zip entry {info.filename!r}"
    try:
        with zf.open(info) as src:
            copy_limited(src, dst, limits, budget, label)
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        raise InputRefused(422, "corrupt_zip", f"{label} is damaged: {exc}") from None
    except NotImplementedError as exc:
        raise InputRefused(422, "unsupported_zip", f"{label}: {exc}") from None
