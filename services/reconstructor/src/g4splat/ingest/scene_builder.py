"""Writing the ingested scene folder from photos, a scene folder or video keyframes.

Each builder fills an empty folder (the stage publishes it afterwards) and returns what it
did as an `IngestResult`. Unreadable photos are skipped and listed; too few usable ones is a
`UserError`.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import (
    Scene,
    Split,
    load_scene,
    read_colmap_model,
    read_split,
    write_colmap_text,
    write_split,
)
from g4splat_shared.scene_io.colmap import is_colmap_model
from g4splat_shared.scene_io.scene import GT_DEPTH_DIR, GT_MESH, METADATA_FILE, SPARSE_MODEL_DIR, TRANSFORMS_FILE

from g4splat.core.errors import UserError
from g4splat.ingest.config import IngestConfig
from g4splat.ingest.images import Photo, UnreadableImage, read_photo, write_photo
from g4splat.ingest.sources import InputKind, natural_sorted
from g4splat.ingest.video import extract_keyframes
from g4splat.ingest.working_view import WorkingView, working_depth, working_keypoints, working_view

Report = Callable[[float, str], None]


@dataclass(frozen=True)
class IngestResult:
    """What ingest produced.

    Attributes:
        kind: how the input was read; from_zip: whether a zip held it.
        images: names in the ingested images/, in natural (capture) order.
        pose_source: 'sparse/0' or 'transforms.json' for posed input, None otherwise.
        resized, undistorted: how many images were resampled for each reason.
        skipped: input photos that could not be decoded.
        sizes: the distinct (width, height) of the ingested images.
        keyframes: for video, one record per kept frame (name, frame index, time, sharpness).
    """

    kind: InputKind
    from_zip: bool
    images: tuple[str, ...]
    pose_source: str | None
    resized: int
    undistorted: int
    skipped: tuple[str, ...]
    sizes: tuple[tuple[int, int], ...]
    keyframes: tuple[dict[str, Any], ...] = ()

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "input": self.kind.value,
            "from_zip": self.from_zip,
            "images": len(self.images),
            "posed": self.pose_source is not None,
            "pose_source": self.pose_source,
            "sizes": [list(s) for s in self.sizes],
            "resized": self.resized,
            "undistorted": self.undistorted,
            "skipped": list(self.skipped),
        }
        if self.kind is InputKind.VIDEO:
            out["keyframes"] = list(self.keyframes)
        return out


def _require_images(count: int, config: IngestConfig, what: str, skipped: Sequence[str]) -> None:
    if count >= config.min_images:
        return
    unreadable = f" ({len(skipped)} could not be decoded, e.g. {skipped[0]})" if skipped else ""
    raise UserError(
        f"{what} gives {count} usable images{unreadable}; at least {config.min_images} overlapping photos are needed",
        code="too_few_images",
    )


def _store(source: Path, target: Path, photo: Photo, view: WorkingView, config: IngestConfig) -> None:
    """Copy the file when its pixels are unchanged (no re-encoding loss), else encode `view`."""
    unchanged = not (view.resized or view.undistorted or photo.reoriented)
    if unchanged and source.suffix.lower() == target.suffix.lower():
        shutil.copyfile(source, target)
    else:
        write_photo(target, view.rgb, jpeg_quality=config.jpeg_quality, exif=photo.exif)


def _link_or_copy(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, target)
    except OSError:
        shutil.copyfile(source, target)


def build_from_photos(
    photos: Sequence[Path], build: Path, config: IngestConfig, report: Report, *, from_zip: bool = False
) -> IngestResult:
    """An unposed scene (images/ only) from photo files given in capture order."""
    images = build / "images"
    images.mkdir(parents=True)
    names, skipped, sizes, resized = [], [], set(), 0
    for i, path in enumerate(photos):
        report(i / max(len(photos), 1), f"photo {path.name}")
        # The photos are JPEG or PNG (the input policy refused the rest): they keep their names.
        name = path.name
        try:
            photo = read_photo(path)
        except UnreadableImage:
            skipped.append(path.name)
            continue
        view = working_view(photo.rgb, None, config.max_image_size)
        _store(path, images / name, photo, view, config)
        names.append(name)
        sizes.add((view.rgb.shape[1], view.rgb.shape[0]))
        resized += view.resized
    _require_images(len(names), config, "the photo folder", skipped)
    return IngestResult(
        InputKind.IMAGE_FOLDER, from_zip, tuple(names), None, resized, 0, tuple(skipped), tuple(sorted(sizes))
    )


def build_from_video(
    path: Path, build: Path, config: IngestConfig, report: Report, *, from_zip: bool = False
) -> IngestResult:
    """An unposed scene of the video's keyframes, `frame_<index>.jpg` (index in decoding order)."""
    images = build / "images"
    images.mkdir(parents=True)
    names, records, sizes, resized = [], [], set(), 0
    for frame in extract_keyframes(path, config.video, lambda message: report(0.0, message)):
        view = working_view(frame.rgb, None, config.max_image_size)
        name = f"frame_{frame.index:06d}.jpg"
        write_photo(images / name, view.rgb, jpeg_quality=config.jpeg_quality)
        names.append(name)
        records.append(
            {
                "name": name,
                "frame": frame.index,
                "time_s": round(frame.time_s, 4),
                "sharpness": round(frame.sharpness, 3),
            }
        )
        sizes.add((view.rgb.shape[1], view.rgb.shape[0]))
        resized += view.resized
    _require_images(len(names), config, f"video {path.name}", [])
    return IngestResult(
        InputKind.VIDEO, from_zip, tuple(names), None, resized, 0, (), tuple(sorted(sizes)), tuple(records)
    )


def _read_scene(root: Path) -> Scene:
    try:
        return load_scene(root)
    except ValueError as exc:
        raise UserError(f"cannot read scene: {exc}", code="bad_scene") from exc


def build_from_scene(
    root: Path,
    build: Path,
    config: IngestConfig,
    report: Report,
    note: Callable[[str], None],
    *,
    from_zip: bool = False,
) -> IngestResult:
    """The scene folder at `root` at the working resolution, pinhole, with its split files,
    metadata and ground truth (depth maps follow their images; the mesh is linked)."""
    scene = _read_scene(root)
    model = None
    if (
        scene.cameras is not None
        and scene.points is not None
        and len(scene.points)
        and is_colmap_model(root / SPARSE_MODEL_DIR)
    ):
        model = read_colmap_model(root / SPARSE_MODEL_DIR)
    images = build / "images"
    images.mkdir(parents=True)
    names, skipped, sizes, resized, undistorted = [], [], set(), 0, 0
    cameras: list[Camera] = []
    observations: dict[str, np.ndarray] = {}
    keypoints: dict[str, np.ndarray] = {}
    ordered = natural_sorted(scene.image_names)
    for i, name in enumerate(ordered):
        report(i / len(ordered), f"image {name}")
        try:
            photo = read_photo(scene.image_path(name))
        except UnreadableImage:
            skipped.append(name)
            continue
        camera = (scene.cameras or {}).get(name)
        view = working_view(photo.rgb, camera, config.max_image_size)
        _store(scene.image_path(name), images / name, photo, view, config)
        names.append(name)
        sizes.add((view.rgb.shape[1], view.rgb.shape[0]))
        resized += view.resized
        undistorted += view.undistorted
        if camera is None or view.camera is None:
            continue
        cameras.append(view.camera)
        if model is not None:
            kps = working_keypoints(model.keypoints[name], camera, view)
            valid = np.isfinite(kps).all(axis=1)
            observations[name], keypoints[name] = model.observations[name][valid], kps[valid]
        depth = scene.read_gt_depth(name) if scene.gt_depth_dir is not None else None
        if depth is not None:
            target = build / GT_DEPTH_DIR / f"{Path(name).stem}.npy"
            target.parent.mkdir(parents=True, exist_ok=True)
            np.save(target, working_depth(depth, view))
    _require_images(len(names), config, f"scene {root}", skipped)
    if skipped:
        note(f"ingest skipped {len(skipped)} unreadable images (e.g. {skipped[0]})")
    pose_source = None
    if scene.cameras is not None:
        if not cameras:
            raise UserError(f"scene {root}: none of its posed images could be read", code="bad_scene")
        pose_source = str(SPARSE_MODEL_DIR) if is_colmap_model(root / SPARSE_MODEL_DIR) else TRANSFORMS_FILE
        write_colmap_text(
            build / SPARSE_MODEL_DIR,
            cameras,
            scene.points if model is not None else None,
            observations if model is not None else None,
            keypoints if model is not None else None,
        )
    _copy_splits(root, build, set(names), note)
    if (root / METADATA_FILE).is_file():
        shutil.copyfile(root / METADATA_FILE, build / METADATA_FILE)
    if scene.gt_mesh_path is not None:
        _link_or_copy(scene.gt_mesh_path, build / GT_MESH)
    return IngestResult(
        InputKind.SCENE, from_zip, tuple(names), pose_source, resized, undistorted, tuple(skipped), tuple(sorted(sizes))
    )


def _copy_splits(root: Path, build: Path, kept: set[str], note: Callable[[str], None]) -> None:
    """split.json and split-N.json, without the images ingest could not read."""
    for path in sorted(root.glob("split*.json")):
        try:
            split = read_split(path)
        except ValueError as exc:
            raise UserError(f"cannot read {path.name}: {exc}", code="bad_scene") from exc
        train = [n for n in split.train if n in kept]
        test = [n for n in split.test if n in kept]
        dropped = len(split.train) + len(split.test) - len(train) - len(test)
        if dropped:
            note(f"{path.name}: {dropped} images left out (unreadable or missing)")
        write_split(build / path.name, Split(train=train, test=test))
