"""`work/planes/` as a loop first found it, so that a loop run again starts from the same planes.

Each loop rewrites the published planes: its generated views join the global planes and the
training views' plane-aware depth is refreshed. A loop run a second time (its worker died, or
the job was resumed with its done marker gone) would otherwise read the planes it had already
changed, or those of later loops, and train on other supervision than the first time.

Every writer of `work/planes/` replaces files atomically (a new file renamed over the old), so
the copy is made of hard links, free in time and space; where the folder cannot be linked (another
file system) the files are copied.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from g4splat.job.layout import PLANES_DIR, loop_planes_before

COMPLETE_MARKER = ".complete"
"""Written last in the copy: a copy without it was interrupted and is made again."""


def _link_or_copy(source: Path, target: Path) -> None:
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def _files(folder: Path) -> list[Path]:
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file() and p.name != COMPLETE_MARKER)


def keep_or_restore_planes(out_dir: Path, loop: int) -> bool:
    """On a loop's first run, keep `work/planes/` as it is; on a later run, put it back.

    Args:
        out_dir: the job folder; loop: the loop's 1-based index.
    Returns:
        True when the planes were restored from the loop's first run, False when they were kept
        (or there are none: the method has no planes stage).
    """
    planes = Path(out_dir) / PLANES_DIR
    kept = loop_planes_before(out_dir, loop)
    if (kept / COMPLETE_MARKER).is_file():
        restore(kept, planes)
        return True
    if not planes.is_dir():
        return False
    shutil.rmtree(kept, ignore_errors=True)
    for relative in _files(planes):
        (kept / relative).parent.mkdir(parents=True, exist_ok=True)
        _link_or_copy(planes / relative, kept / relative)
    (kept / COMPLETE_MARKER).write_text("")
    return False


def restore(kept: Path, planes: Path) -> None:
    """Make `planes` hold exactly the files of `kept`: each replaced atomically (so a reader
    never sees half a file), then the files `kept` lacks removed."""
    wanted = set(_files(kept))
    for relative in sorted(wanted):
        target = planes / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        staged = target.with_name(f".{target.name}.restoring")
        staged.unlink(missing_ok=True)
        _link_or_copy(kept / relative, staged)
        os.replace(staged, target)
    for relative in _files(planes):
        if relative not in wanted:
            (planes / relative).unlink()
