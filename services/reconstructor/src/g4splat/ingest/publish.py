"""Publishing a folder built under a temporary name, so readers never see half of one."""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def fresh_dir(path: Path) -> Path:
    """`path` as a new empty folder (whatever was there is removed)."""
    remove_path(path)
    path.mkdir(parents=True)
    return path


def remove_path(path: Path) -> None:
    """Remove a file, a symlink (not its target) or a folder tree; nothing when absent."""
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)


def publish_dir(staged: Path, final: Path) -> Path:
    """Move the finished folder (or symlink) `staged` to `final`, replacing what was there.

    The old `final` is first renamed aside, so a crash leaves either the old folder, no folder
    (the stage then simply runs again), or the new one; never a mix.
    """
    staged, final = Path(staged), Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    aside = final.with_name(f".{final.name}.old")
    remove_path(aside)
    if final.is_symlink() or final.exists():
        os.replace(final, aside)
    os.replace(staged, final)
    remove_path(aside)
    return final
