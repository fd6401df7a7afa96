"""Unpacking a zip input without letting it write outside its folder or fill the disk."""

from __future__ import annotations

import stat
import zipfile
from pathlib import Path, PurePosixPath

from g4splat.core.errors import UserError
from g4splat.ingest.publish import fresh_dir

_CHUNK = 1 << 20
JUNK_NAMES = frozenset({"__MACOSX", "Thumbs.db", "desktop.ini"})
"""Names of system clutter that is never input (hidden files are skipped too)."""


def is_junk_name(name: str) -> bool:
    return name.startswith(".") or name in JUNK_NAMES


def unpack_zip(zip_path: Path, target: Path, max_bytes: int) -> Path:
    """Extract `zip_path` into the fresh folder `target`; returns `target`.

    Entries with absolute paths or `..`, symlinks and hidden or junk entries (`__MACOSX`,
    dot files) are skipped; the byte budget counts what is actually written, not what the zip
    claims.

    Raises:
        UserError: not a readable zip, no files in it, or more than `max_bytes` unpacked.
    """
    try:
        archive = zipfile.ZipFile(zip_path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise UserError(f"{zip_path.name} is not a readable zip ({exc})", code="bad_zip") from None
    with archive:
        entries = [info for info in archive.infolist() if _wanted(info)]
        if not entries:
            raise UserError(f"{zip_path.name} holds no files", code="empty_zip")
        fresh_dir(target)
        budget = max_bytes
        for info in entries:
            out = target.joinpath(*_entry_path(info).parts)
            out.parent.mkdir(parents=True, exist_ok=True)
            try:
                with archive.open(info) as src, open(out, "wb") as dst:
                    while chunk := src.read(_CHUNK):
                        budget -= len(chunk)
                        if budget < 0:
                            raise UserError(
                                f"{zip_path.name} unpacks to more than {max_bytes} bytes", code="zip_too_large"
                            )
                        dst.write(chunk)
            except (zipfile.BadZipFile, OSError, EOFError) as exc:
                raise UserError(f"{zip_path.name}: cannot extract {info.filename} ({exc})", code="bad_zip") from None
    return target


def _entry_path(info: zipfile.ZipInfo) -> PurePosixPath:
    return PurePosixPath(info.filename.replace("\\", "/"))


def _wanted(info: zipfile.ZipInfo) -> bool:
    if info.is_dir() or stat.S_ISLNK(info.external_attr >> 16):
        return False
    path = _entry_path(info)
    if path.is_absolute() or ".." in path.parts or not path.parts:
        return False
    return not any(is_junk_name(part) for part in path.parts)
