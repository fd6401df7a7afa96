"""What the user gave: a scene folder, a folder of photos, a zip of either, or a video."""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum
from pathlib import Path, PurePosixPath

from g4splat_shared.input_policy import (
    PHOTO_SUFFIXES,
    VIDEO_SUFFIXES,
    InputLimits,
    InputRefused,
    check_file_count,
    check_photo,
    is_junk,
    is_junk_name,
    refuse_photo_format,
)

from g4splat.core.errors import UserError
from g4splat.ingest.archive import unpack_zip

_DIGIT_RUNS = re.compile(r"(\d+)")


class InputKind(str, Enum):
    """How the input was read (the zip case records what the zip held)."""

    SCENE = "scene"
    IMAGE_FOLDER = "image_folder"
    VIDEO = "video"
    SINGLE_PHOTO = "single_photo"


@dataclass(frozen=True)
class ResolvedInput:
    """The input after unpacking.

    Attributes:
        kind: scene folder (has images/), plain folder of photos, video, or one photo (a photo
            file, or a folder or zip holding just one).
        path: the scene root, the photo folder, the video file or the photo.
        from_zip: whether it came out of a zip.
        photos: for IMAGE_FOLDER, the photo files in natural order; for SINGLE_PHOTO, the photo;
            empty otherwise.
        ignored: files next to the photos that are neither photos nor part of a scene.
    """

    kind: InputKind
    path: Path
    from_zip: bool = False
    photos: tuple[Path, ...] = ()
    ignored: tuple[str, ...] = ()


def natural_key(name: str) -> tuple:
    """Sort key that orders digit runs by value: frame2 < frame10; ties broken by the name.

    Timestamps such as TUM's `1341847980.722988.png` (fixed number of decimals) keep their order.
    """
    parts = _DIGIT_RUNS.split(name.lower())
    return tuple(int(p) if i % 2 else p for i, p in enumerate(parts)), name


def natural_sorted(names: list[str]) -> list[str]:
    return sorted(names, key=natural_key)


def resolve_input(path: Path, unpack_dir: Path, limits: InputLimits) -> ResolvedInput:
    """Decide what `path` is; a zip is unpacked into `unpack_dir` first. Every photo is checked
    by the input policy the API applies too (`g4splat_shared.input_policy`).

    Raises:
        UserError: missing path, unsupported file type, an input the policy refuses (with its
            code and message), or a folder with neither images nor exactly one video.
    """
    try:
        return _resolve(Path(path), unpack_dir, limits)
    except InputRefused as exc:
        raise UserError(exc.message, code=exc.code) from None


def _resolve(path: Path, unpack_dir: Path, limits: InputLimits) -> ResolvedInput:
    if not path.exists():
        raise UserError(f"input not found: {path}", code="input_missing")
    if path.is_file():
        suffix = path.suffix.lower()
        if suffix == ".zip":
            root = unpack_zip(path, unpack_dir, limits)
            resolved = _resolve_folder(root, _Labels(root, from_zip=True), limits)
            return ResolvedInput(resolved.kind, resolved.path, True, resolved.photos, resolved.ignored)
        if suffix in VIDEO_SUFFIXES:
            return ResolvedInput(InputKind.VIDEO, path)
        refuse_photo_format(path.name, f"file {path.name!r}")
        if suffix in PHOTO_SUFFIXES:
            check_photo(path, f"file {path.name!r}", limits)
            return ResolvedInput(InputKind.SINGLE_PHOTO, path, photos=(path,))
        raise UserError(
            f"unsupported input file {path.name!r}: give a scene folder, a folder of photos "
            f"({', '.join(PHOTO_SUFFIXES)}), a .zip of either, or a video ({', '.join(VIDEO_SUFFIXES)})",
            code="input_unsupported",
        )
    return _resolve_folder(path, _Labels(path, from_zip=False), limits)


@dataclass(frozen=True)
class _Labels:
    """Names files in messages as the API does: `zip entry 'a/b.png'` or `file 'b.png'`."""

    root: Path
    from_zip: bool

    @property
    def what(self) -> str:
        return "the zip" if self.from_zip else str(self.root)

    def __call__(self, path: Path) -> str:
        relative = path.relative_to(self.root).as_posix()
        return f"zip entry {relative!r}" if self.from_zip else f"file {relative!r}"


def _check_photos(photos: list[Path], labels: _Labels, limits: InputLimits) -> None:
    """The input policy on a photo set: its size, then each photo decoded once."""
    check_file_count(len(photos), limits, f"photos in {labels.what}")
    for photo in photos:
        check_photo(photo, labels(photo), limits)


def _scene_images(images: Path) -> list[Path]:
    """Every file of a scene's images/ (clutter left out): each must be a photo, as in the API."""
    return sorted(
        p for p in images.rglob("*") if p.is_file() and not is_junk(PurePosixPath(p.relative_to(images).as_posix()))
    )
def _only_unposed_photo(scene: Path) -> Path | None:
    """The photo of a scene folder whose images/ holds just one and that has no poses (what the
    API stores for a one-photo upload), else None."""
    if (scene / "sparse").exists() or (scene / "transforms.json").exists():
        return None
    photos = [p for p in (scene / "images").iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES]
    return photos[0] if len(photos) == 1 else None


def _resolve_folder(folder: Path, labels: _Labels, limits: InputLimits) -> ResolvedInput:
    if (folder / "images").is_dir():
        _check_photos(_scene_images(folder / "images"), labels, limits)
        only = _only_unposed_photo(folder)
        if only is not None:
            return ResolvedInput(InputKind.SINGLE_PHOTO, only, photos=(only,))
        return ResolvedInput(InputKind.SCENE, folder)
    entries = sorted((p for p in folder.iterdir() if not is_junk_name(p.name)), key=lambda p: natural_key(p.name))
    for entry in entries:
        if entry.is_file():
            refuse_photo_format(entry.name, labels(entry))
    photos = tuple(p for p in entries if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)
    videos = [p for p in entries if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES]
    folders = [p for p in entries if p.is_dir()]
    others = tuple(p.name for p in entries if p.is_file() and p not in photos and p not in videos)
    # A zip of photos is what an upload is, so every file in it must be a photo, as the API
    # rules; a folder on disk may hold other files (notes, a video next to the photos).
    checked = [p for p in entries if p.is_file()] if labels.from_zip else list(photos)
    _check_photos(checked, labels, limits)
    if len(photos) == 1 and not videos:
        return ResolvedInput(InputKind.SINGLE_PHOTO, photos[0], photos=photos, ignored=others)
    if photos:
        return ResolvedInput(
            InputKind.IMAGE_FOLDER, folder, photos=photos, ignored=others + tuple(v.name for v in videos)
        )
    if len(videos) == 1:
        return ResolvedInput(InputKind.VIDEO, videos[0], ignored=others)
    if len(folders) == 1 and not videos:
        return _resolve_folder(folders[0], labels, limits)
    found = f"{len(videos)} videos" if videos else f"{len(folders)} folders and {len(others)} other files"
    raise UserError(
        f"{labels.what} holds no photos ({', '.join(PHOTO_SUFFIXES)}) and no images/ folder ({found}); give "
        "a scene folder, a folder of photos or a single video",
        code="no_images",
    )
