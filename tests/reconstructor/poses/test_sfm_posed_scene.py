"""The SfM branch of the poses stage without COLMAP: a made-up SfM result written as the job's
posed scene, and the errors a failed SfM gives."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from g4splat_shared.camera import Distortion
from g4splat_shared.enums import Method, Preset
from g4splat_shared.scene_io import ColmapModel, SparsePoints, Split, load_scene, read_colmap_model
from g4splat_shared.scene_io.undistort import distort_normalized
from PIL import Image

from fixtures import box_room
from g4splat.config import resolve_config
from g4splat.core.errors import UserError
from g4splat.ingest.stage import IngestStage
from g4splat.job.context import JobContext
from g4splat.poses.posed_scene import POSED_SCENE_DIR, posed_scene_dir, write_sfm_scene
from g4splat.poses.sfm import MatchingMode, SfmResult
from g4splat.poses.stage import PosesStage


@pytest.fixture(scope="module")
def sfm_like(tmp_path_factory):
    """An unposed scene and an SfM result for it with a radial lens and observed points."""
    root = tmp_path_factory.mktemp("unposed")
    cams = [replace(c, distortion=Distortion(k1=-0.08)) for c in box_room.orbit_cameras(4, 96, 72)]
    (root / "images").mkdir()
    for i, cam in enumerate(cams):
        Image.fromarray(np.full((72, 96, 3), 40 * i, np.uint8)).save(root / "images" / cam.name)
    (root / "scene.json").write_text('{"scale": "metres", "up": [0, 0, 1], "kind": "box"}')
    rng = np.random.default_rng(0)
    xyz = rng.uniform(box_room.LO + 0.3, box_room.HI - 0.3, (2000, 3))
    observations, keypoints = {}, {}
    for cam in cams:
        local = xyz @ cam.R.T + cam.t
        with np.errstate(divide="ignore", invalid="ignore"):
            normalized = local[:, :2] / local[:, 2:]
        uv = distort_normalized(normalized, cam.distortion) * cam.fx + [cam.cx, cam.cy]
        # Within the field of view only: further out the radial polynomial folds back inwards.
        inside = (np.abs(normalized * cam.fx) < [44, 32]).all(axis=1)
        seen = (local[:, 2] > 0.3) & inside & (np.abs(uv - [48, 36]) < [44, 32]).all(axis=1)
        observations[cam.name], keypoints[cam.name] = np.flatnonzero(seen) + 1, uv[seen]
    points = SparsePoints(xyz=xyz, rgb=np.zeros((2000, 3)), error=np.zeros(2000), ids=np.arange(1, 2001))
    model = ColmapModel(cameras=cams, points=points, observations=observations, keypoints=keypoints)
    result = SfmResult(
        model=model,
        image_names=tuple(c.name for c in cams) + ("lost.png",),
        matching=MatchingMode.EXHAUSTIVE,
        pairs=6,
        models=1,
    )
    return root, result, xyz


def test_the_sfm_scene_is_pinhole_and_consistent(sfm_like, tmp_path):
    root, result, xyz = sfm_like
    names = [c.name for c in result.model.cameras]
    split = Split(train=names[:2], test=[])
    summary = write_sfm_scene(
        load_scene(root), result, split, tmp_path, jpeg_quality=95, min_training_views=2, report=lambda f, m: None
    )
    posed = load_scene(tmp_path / POSED_SCENE_DIR)
    assert posed.image_names == sorted(names) and posed.split == split
    assert posed.metadata == {"kind": "box"}, "SfM's frame is not the input's metric frame"
    model = read_colmap_model(tmp_path / POSED_SCENE_DIR / "sparse" / "0")
    seen_by_train = set(result.model.observations[names[0]]) & set(result.model.observations[names[1]])
    assert set(model.points.ids.tolist()) == seen_by_train and summary["points_seen_by_train_views"] == len(
        seen_by_train
    )
    by_id = {int(i): k for k, i in enumerate(model.points.ids)}
    for cam in model.cameras:
        assert cam.distortion is None
        ids = model.observations[cam.name]
        uv, _ = cam.project(xyz[[int(i) - 1 for i in ids]])
        np.testing.assert_allclose(model.keypoints[cam.name], uv, atol=1e-3)
        assert all(int(i) in by_id for i in ids)

    loose = write_sfm_scene(
        load_scene(root),
        result,
        split,
        tmp_path / "loose",
        jpeg_quality=95,
        min_training_views=1,
        report=lambda f, m: None,
    )
    seen_by_any = set(result.model.observations[names[0]]) | set(result.model.observations[names[1]])
    assert loose["points_seen_by_train_views"] == len(seen_by_any) > len(seen_by_train)


def _context(scene_dir, out_dir, **poses):
    return JobContext(
        scene_dir=scene_dir, out_dir=out_dir, config=resolve_config(Preset.TEST, {"poses": poses}),
        method=Method.TWO_DGS, preset=Preset.TEST, seed=0,
    )  # fmt: skip


def test_unrelated_photos_fail_sfm_with_a_user_error(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    for i in range(3):
        noise = np.random.default_rng(i).integers(0, 256, (60, 80, 3), dtype=np.uint8)
        Image.fromarray(noise).save(folder / f"{i}.png")
    ctx = _context(folder, tmp_path / "out")
    IngestStage().run(ctx)
    with pytest.raises(UserError, match=r"registered 0 of 3 images") as err:
        PosesStage().run(ctx)
    assert err.value.code == "sfm_failed"


def test_given_poses_are_linked_not_copied(tmp_path):
    scene = box_room.write_scene(tmp_path / "scene", count=6, width=32, height=24, train=2)
    ctx = _context(scene, tmp_path / "out")
    summary = PosesStage().run(ctx)
    assert (tmp_path / "out" / POSED_SCENE_DIR).is_symlink()
    assert posed_scene_dir(ctx) == scene.resolve()
    assert summary["pose_source"] == "sparse/0" and "sfm" not in summary
    assert summary["scene_frame"]["up_source"] == "camera_up"
