"""Stage `poses`: pose the scene (given poses, or SfM for unposed input), estimate its up
direction and scale, choose training and test views, undistort them.

Reads the ingested scene (`work/ingest/scene/`). Publishes the posed scene
(`work/poses/scene/`, see `posed_scene`), `work/poses/scene_frame.json` (`SceneFrame`) and
`work/poses/views.json` (`PosedViews`); undistorted copies of distorted images go to
`work/poses/undistorted/`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_with
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import Scene, load_scene, undistort_image
from PIL import Image

from g4splat.core.errors import UserError
from g4splat.job.context import JobContext
from g4splat.job.layout import ingested_scene_dir
from g4splat.poses.posed_scene import link_given_scene, load_posed_scene, pose_unposed_scene, posed_scene_dir
from g4splat.poses.up_and_scale import estimate_scene_frame
from g4splat.poses.views import PosedView, PosedViews, evenly_spaced, spread_views


def choose_views(scene: Scene, views: int | None, ctx: JobContext) -> tuple[list[str], list[str]]:
    """(train names, test names) for `--views` (see `PosesConfig.views`)."""
    posed = scene.cameras or {}
    if views is not None and (scene.root / f"split-{views}.json").exists():
        split_scene = load_posed_scene(scene.root, split_file=f"split-{views}.json")
        train, test = split_scene.train_names(), split_scene.test_names()
    elif views is not None:
        test = scene.test_names()
        held_out = set(test)
        candidates = [n for n in scene.image_names if n in posed and n not in held_out]
        if views > len(candidates):
            raise UserError(
                f"--views {views} asks for more views than the {len(candidates)} posed training "
                "candidates of the scene",
                code="too_few_views",
            )
        picked = spread_views([posed[n] for n in candidates], views)
        train = [candidates[i] for i in sorted(picked)]
        if scene.split is None:
            chosen = set(train)
            test = [n for n in candidates if n not in chosen]
    else:
        train, test = scene.train_names(), scene.test_names()
    unposed = [n for n in train + test if n not in posed]
    if unposed:
        ctx.note(f"{len(unposed)} images have no pose and are left out (e.g. {unposed[0]})")
    train = [n for n in train if n in posed]
    test = [n for n in test if n in posed]
    if len(train) < 2:
        raise UserError(
            f"need at least 2 posed training views, the scene gives {len(train)}", code="too_few_views"
        )
    return train, test


def _pinhole_view(scene: Scene, camera: Camera, undistorted_dir: Path) -> PosedView:
    source = scene.image_path(camera.name)
    if camera.distortion is None or camera.distortion.is_zero():
        return PosedView(camera=camera, image_path=source)
    image, pinhole = undistort_image(scene.read_image(camera.name), camera)
    target = undistorted_dir / f"{camera.name}.png"
    atomic_write_with(target, lambda tmp: Image.fromarray(image).save(tmp))
    return PosedView(camera=pinhole, image_path=target)


class PosesStage:
    name = "poses"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        config = ctx.config.poses
        source = _read_scene(ingested_scene_dir(ctx.out_dir, ctx.scene_dir))
        views = config.views
        sfm: dict[str, Any] = {}
        if source.cameras is None:
            sfm = pose_unposed_scene(ctx, source)
            views = None  # the SfM branch's split.json already holds the --views choice
        else:
            link_given_scene(source.root, ctx.out_dir)
        scene = load_posed_scene(posed_scene_dir(ctx))
        frame = estimate_scene_frame(
            list((scene.cameras or {}).values()),
            scene.points.xyz if scene.points is not None else np.zeros((0, 3)),
            config.frame,
            metadata=scene.metadata,
            seed=ctx.seed,
        )
        frame.save(ctx.out_dir)
        train, test = choose_views(scene, views, ctx)
        test = evenly_spaced(test, config.max_test_views)
        cameras = scene.cameras or {}
        undistorted_dir = ctx.stage_dir(self.name) / "undistorted"
        train_views, test_views = [], []
        for i, name in enumerate(train + test):
            ctx.report(i / max(len(train) + len(test), 1), f"view {name}")
            view = _pinhole_view(scene, cameras[name], undistorted_dir)
            (train_views if i < len(train) else test_views).append(view)
        PosedViews(train=tuple(train_views), test=tuple(test_views)).save(ctx.out_dir)
        return {
            "train_views": train,
            "test_views": len(test),
            "undistorted": sum(v.image_path.parent == undistorted_dir for v in train_views + test_views),
            "pose_source": "sfm" if sfm else _given_pose_source(scene),
            **({"sfm": sfm} if sfm else {}),
            "scene_frame": frame.to_json(),
        }


def _given_pose_source(scene: Scene) -> str:
    return "sparse/0" if (scene.root / "sparse" / "0").is_dir() else "transforms.json"


def _read_scene(scene_dir: Path) -> Scene:
    try:
        return load_scene(scene_dir)
    except ValueError as exc:
        raise UserError(f"cannot read scene: {exc}", code="bad_scene") from exc
