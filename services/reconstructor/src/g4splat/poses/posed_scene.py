"""The posed scene every stage after `poses` reads: `work/poses/scene/`.

For input that came with poses it is a link to the ingested scene; for unposed input the
poses stage writes it from the SfM model (`write_sfm_scene`): the registered images,
undistorted to pinhole cameras, a COLMAP text model with the points the training views see,
and split.json with the chosen training views.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import Scene, Split, load_scene, write_colmap_text, write_split
from g4splat_shared.scene_io.scene import METADATA_FILE, SPARSE_MODEL_DIR

from g4splat.core.errors import UserError
from g4splat.ingest.images import read_photo, write_photo
from g4splat.ingest.publish import fresh_dir, publish_dir
from g4splat.ingest.sources import natural_sorted
from g4splat.ingest.working_view import working_keypoints, working_view
from g4splat.job.context import JobContext
from g4splat.job.layout import POSED_SCENE_DIR
from g4splat.poses.sfm import SfmResult, run_sfm
from g4splat.poses.view_selection import points_seen_by, training_split

_NO_RESIZE = 1 << 30
# A metric input stays metric only with its own poses; SfM picks its own frame and unit.
_FRAME_KEYS = ("scale", "up")


def posed_scene_dir(ctx: JobContext) -> Path:
    """The posed scene of the job (resolved), or `ctx.scene_dir` before the poses stage ran
    (a posed scene handed to a later stage directly, as stage tests do)."""
    published = ctx.out_dir / POSED_SCENE_DIR
    return published.resolve() if published.exists() else ctx.scene_dir


def load_posed_scene(scene_dir: Path, split_file: str = "split.json") -> Scene:
    """The scene, refusing folders that cannot be read and scenes without poses.

    Raises:
        UserError: unreadable scene, or no poses (sparse/0 or transforms.json).
    """
    try:
        scene = load_scene(scene_dir, split_file=split_file)
    except ValueError as exc:
        raise UserError(f"cannot read scene: {exc}", code="bad_scene") from exc
    if scene.cameras is None:
        raise UserError(
            f"{scene_dir} has no poses (no sparse/0 or transforms.json): unposed input needs the "
            "SfM stage: run the poses stage on it first",
            code="unposed",
        )
    return scene


def pose_unposed_scene(ctx: JobContext, scene: Scene) -> dict[str, Any]:
    """The SfM branch of the poses stage: pose `scene`'s images, choose the training views,
    write the posed scene. Returns the SfM part of the stage summary.

    Raises:
        UserError: COLMAP could not build a model, or registered fewer images than
            `poses.sfm.min_registered_images`, or `--views` asks for more than it registered.
    """
    config = ctx.config.poses
    names = natural_sorted(scene.image_names)
    ctx.report(0.0, f"structure from motion on {len(names)} images")
    work = ctx.stage_dir("poses") / "colmap"
    result = run_sfm(scene.root / "images", names, work, config.sfm, seed=ctx.seed)
    registered = len(result.registered) if result is not None else 0
    if result is None or registered < config.sfm.min_registered_images:
        raise UserError(
            f"structure from motion registered {registered} of {len(names)} images (need "
            f"{config.sfm.min_registered_images}): the photos overlap too little or lack texture; "
            "take more photos with more overlap",
            code="sfm_failed",
        )
    if result.unregistered:
        models = f"; of COLMAP's {result.models} models the one with most images is kept" if result.models > 1 else ""
        ctx.note(
            f"SfM left {len(result.unregistered)} of {len(names)} images unregistered "
            f"(e.g. {result.unregistered[0]}){models}"
        )
    cameras = {c.name: c for c in result.model.cameras}
    split = training_split(names, cameras, config.views, scene.split)
    ctx.report(0.7, "writing the posed scene")
    written = write_sfm_scene(
        scene,
        result,
        split,
        ctx.out_dir,
        jpeg_quality=ctx.config.ingest.jpeg_quality,
        min_training_views=config.sfm.point_min_training_views,
        report=lambda f, m: ctx.report(0.7 + 0.3 * f, m),
    )
    return {**result.summary(), **written, "train_views": len(split.train), "test_views": len(split.test)}


def link_given_scene(scene_root: Path, out_dir: Path) -> Path:
    """Publish an already posed scene as the job's posed scene (a symlink, nothing copied)."""
    final = Path(out_dir) / POSED_SCENE_DIR
    staged = final.with_name(f".{final.name}.link")
    if staged.is_symlink() or staged.exists():
        staged.unlink()
    final.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(Path(scene_root).resolve(), staged, target_is_directory=True)
    return publish_dir(staged, final)


def write_sfm_scene(
    source: Scene,
    result: SfmResult,
    split: Split,
    out_dir: Path,
    *,
    jpeg_quality: int,
    min_training_views: int,
    report: Callable[[float, str], None],
) -> dict[str, Any]:
    """Write the posed scene of an SfM result; returns counts for the stage summary.

    Args:
        source: the unposed (ingested) scene whose images SfM posed.
        result: its SfM model (cameras with the estimated distortion).
        split: training and test views among the registered images.
        out_dir: the job folder.
        jpeg_quality: for undistorted JPEG images.
        min_training_views: a point is kept when this many training views observe it.
    """
    final = Path(out_dir) / POSED_SCENE_DIR
    build = fresh_dir(final.with_name(f".{final.name}.partial"))
    model = result.model
    cameras: list[Camera] = []
    keypoints = {}
    registered = result.registered
    for i, name in enumerate(registered):
        report(i / max(len(registered), 1), f"undistorting {name}")
        raw = model.camera(name)
        view = working_view(read_photo(source.image_path(name)).rgb, raw, _NO_RESIZE)
        write_photo(build / "images" / name, view.rgb, jpeg_quality=jpeg_quality)
        cameras.append(view.camera)
        keypoints[name] = working_keypoints(model.keypoints[name], raw, view)
    supported = points_seen_by(model.points, model.observations, keypoints, split.train, min_views=min_training_views)
    write_colmap_text(
        build / SPARSE_MODEL_DIR, cameras, supported.points, *_finite(supported.observations, supported.keypoints)
    )
    write_split(build / "split.json", split)
    metadata = {k: v for k, v in source.metadata.items() if k not in _FRAME_KEYS}
    if metadata:
        atomic_write_json(build / METADATA_FILE, metadata)
    publish_dir(build, final)
    return {"points_seen_by_train_views": len(supported.points)}


def _finite(observations: dict, keypoints: dict) -> tuple[dict, dict]:
    """Observations whose keypoint could be undistorted (nan keypoints dropped)."""
    obs, kps = {}, {}
    for name, ids in observations.items():
        valid = np.isfinite(keypoints[name]).all(axis=1)
        obs[name], kps[name] = ids[valid], keypoints[name][valid]
    return obs, kps
