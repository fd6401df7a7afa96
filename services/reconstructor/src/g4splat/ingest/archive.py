"""Unpacking a zip input under the input policy: every entry is judged before one is extracted."""

from __future__ import annotations

from pathlib import Path

from g4splat_shared.input_policy import (
    ByteBudget,
    InputLimits,
    InputRefused,
    check_zip_entries,
    extract_entry,
    is_junk,
    open_zip,
)

from g4splat.ingest.publish import fresh_dir


def unpack_zip(zip_path: Path, target: Path, limits: InputLimits) -> Path:
    """Extract `zip_path` into the fresh folder `target`; returns `target`.

    System clutter (`__MACOSX/`, dot files) is left out; the byte budget counts what is actually
    written, not what the zip claims.

    Raises:
        InputRefused: not a readable zip (corrupt_zip), an unsafe entry, a limit passed or a zip
            bomb (see `g4splat_shared.input_policy.check_zip_entries`), or no files (no_images).
    """
    with open_zip(zip_path, zip_path.name) as archive:
        files = check_zip_entries(archive.infolist(), limits)
        entries = [(path, info) for path, info in files.items() if not is_junk(path)]
        if not entries:
            raise InputRefused(422, "no_images", "the zip holds no images")
        fresh_dir(target)
        budget = ByteBudget(limits.max_total_bytes, "unzipped archive")
        for path, info in entries:
            extract_entry(archive, info, target.joinpath(*path.parts), limits, budget)
    return target
