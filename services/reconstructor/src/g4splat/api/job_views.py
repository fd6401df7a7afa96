"""What the web app shows of a job's folder: its cameras, photos, test renders and loop report.

Read-only views over the job folder (ARCHITECTURE.md's output layout), as plain data:

    input/images/<name>                      the uploaded photos
    out/work/ingest/scene/images/<name>      the photos as ingested (a video's keyframes)
    out/cameras/transforms.json              training views, then `generated/<name>` views
    out/cameras/generated/<name>             the generated views' images
    out/renders/test/<stem>.png              test-view renders
    out/renders/<name>.png                   other renders (the mesh preview)
    out/report/loop<N>/<view>.<kind>.png     the generative loops' pictures
    out/manifest.json                        stage summaries (the loops' figures)

Images are addressed by a collection and a file name (`ImageCollection`, `image_path`), never
by a client-supplied path, so nothing outside these folders can be named.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from g4splat_shared.camera import Camera
from g4splat_shared.scene_io.transforms_json import read_transforms_json

GENERATED_PREFIX = "generated/"
PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg")
# The ingest stage's published scene (g4splat.ingest.stage.INGESTED_SCENE_DIR, not imported:
# that module loads the decoders).
_INGESTED_IMAGES = Path("out") / "work" / "ingest" / "scene" / "images"
_LOOP = re.compile(r"^loop([1-9][0-9]*)$")
_IMAGE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*\.(png|jpe?g)$", re.IGNORECASE)
LOOP_PICTURES = ("render", "mask", "completed", "image")


class ImageCollection(str, Enum):
    """Folders of a job whose images the API serves."""

    PHOTOS = "photos"
    GENERATED = "generated"
    TEST_RENDERS = "test_renders"
    RENDERS = "renders"


@dataclass(frozen=True)
class CameraView:
    """A view with a camera: `kind` is 'train' or 'generated'; `image` the collection's file name."""

    kind: str
    camera: Camera
    image: str | None


@dataclass(frozen=True)
class HeldOutView:
    """A held-out view: its render (in `test_renders`) and its photo (in `photos`), by file name."""

    name: str
    render: str
    photo: str | None


@dataclass(frozen=True)
class LoopView:
    """One generated view of a loop: the file names of its pictures, by kind (LOOP_PICTURES)."""

    name: str
    pictures: dict[str, str]


@dataclass(frozen=True)
class LoopReport:
    """One generative loop: the stage's summary from the manifest and its pictures."""

    loop: int
    status: str | None
    seconds: float | None
    summary: dict[str, Any]
    views: list[LoopView]


def _is_image_name(name: str) -> bool:
    return bool(_IMAGE_NAME.fullmatch(name)) and ".." not in name


def _photo_dirs(job_dir: Path) -> list[Path]:
    return [job_dir / "input" / "images", job_dir / _INGESTED_IMAGES]


def collection_dirs(job_dir: Path, collection: ImageCollection | str) -> list[Path]:
    """The folders a collection's files come from, first match wins; loops are 'loop<N>'."""
    out = job_dir / "out"
    if collection == ImageCollection.PHOTOS:
        return _photo_dirs(job_dir)
    if collection == ImageCollection.GENERATED:
        return [out / "cameras" / "generated"]
    if collection == ImageCollection.TEST_RENDERS:
        return [out / "renders" / "test"]
    if collection == ImageCollection.RENDERS:
        return [out / "renders"]
    if isinstance(collection, str) and _LOOP.fullmatch(collection):
        return [out / "report" / collection]
    return []


def image_path(job_dir: Path, collection: str, name: str) -> Path | None:
    """The file `name` of `collection` in the job, or None when there is none (or it is not an image)."""
    if not _is_image_name(name):
        return None
    try:
        known = ImageCollection(collection)
    except ValueError:
        known = collection
    for folder in collection_dirs(job_dir, known):
        path = folder / name
        if path.is_file():
            return path
    return None


def _photo_by_stem(job_dir: Path, stem: str) -> str | None:
    for folder in _photo_dirs(job_dir):
        for suffix in (*PHOTO_SUFFIXES, *(s.upper() for s in PHOTO_SUFFIXES)):
            if (folder / f"{stem}{suffix}").is_file():
                return f"{stem}{suffix}"
    return None


def camera_views(job_dir: Path) -> list[CameraView]:
    """Training then generated views from `out/cameras/transforms.json`; empty before export.

    Raises:
        ValueError: the file is there but malformed.
    """
    path = job_dir / "out" / "cameras" / "transforms.json"
    if not path.is_file():
        return []
    with open(path, encoding="utf-8") as fh:
        file_paths = [str(f.get("file_path", "")) for f in json.load(fh).get("frames", [])]
    frames = read_transforms_json(path, skip_missing_images=False)
    views = []
    for file_path, frame in zip(file_paths, frames, strict=False):
        name = frame.camera.name
        if file_path.startswith(GENERATED_PREFIX):
            found = image_path(job_dir, ImageCollection.GENERATED.value, name)
            views.append(CameraView("generated", frame.camera, name if found else None))
        else:
            found = image_path(job_dir, ImageCollection.PHOTOS.value, name)
            views.append(CameraView("train", frame.camera, name if found else None))
    return views


def held_out_views(job_dir: Path) -> list[HeldOutView]:
    """Test-view renders with the photo of the same stem, in name order."""
    folder = job_dir / "out" / "renders" / "test"
    if not folder.is_dir():
        return []
    renders = sorted(p for p in folder.iterdir() if p.is_file() and _is_image_name(p.name))
    return [HeldOutView(name=p.stem, render=p.name, photo=_photo_by_stem(job_dir, p.stem)) for p in renders]


def renders(job_dir: Path) -> list[str]:
    """File names of the top-level renders (the mesh preview)."""
    folder = job_dir / "out" / "renders"
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if p.is_file() and _is_image_name(p.name))


def _manifest_stages(out_dir: Path) -> dict[str, dict[str, Any]]:
    path = out_dir / "manifest.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError):
        return {}
    stages = doc.get("stages", []) if isinstance(doc, dict) else []
    return {s["name"]: s for s in stages if isinstance(s, dict) and isinstance(s.get("name"), str)}


def _loop_views(folder: Path) -> list[LoopView]:
    grouped: dict[str, dict[str, str]] = {}
    for path in sorted(folder.iterdir()) if folder.is_dir() else []:
        stem, _, kind = path.stem.rpartition(".")
        if path.is_file() and _is_image_name(path.name) and stem and kind in LOOP_PICTURES:
            grouped.setdefault(stem, {})[kind] = path.name
    return [LoopView(name=name, pictures=pictures) for name, pictures in grouped.items()]


def loop_reports(job_dir: Path) -> list[LoopReport]:
    """The generative loops that ran or left pictures, in loop order."""
    out = job_dir / "out"
    stages = _manifest_stages(out)
    numbers = {int(m.group(1)) for name in stages if (m := _LOOP.fullmatch(name))}
    report_dir = out / "report"
    if report_dir.is_dir():
        numbers |= {int(m.group(1)) for p in report_dir.iterdir() if p.is_dir() and (m := _LOOP.fullmatch(p.name))}
    reports = []
    for n in sorted(numbers):
        stage = stages.get(f"loop{n}", {})
        summary = stage.get("summary")
        reports.append(
            LoopReport(
                loop=n,
                status=stage.get("status"),
                seconds=stage.get("seconds"),
                summary=summary if isinstance(summary, dict) else {},
                views=_loop_views(report_dir / f"loop{n}"),
            )
        )
    return reports
