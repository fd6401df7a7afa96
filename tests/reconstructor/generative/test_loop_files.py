"""The loop's records and files, the newest-surfels lookup, plane targets, generated cameras in
`cameras/`, report thumbnails and the loop's training settings."""

from __future__ import annotations

import json

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.scene_io.colmap import read_colmap_model

from g4splat.export.cameras import GeneratedFrame, write_cameras
from g4splat.generative import files
from g4splat.generative.config import GenerativeConfig, LoopTraining
from g4splat.generative.loop_training import loop_train_config, surfels_before
from g4splat.generative.plane_targets import lift_plane_points, plane_targets
from g4splat.generative.report import thumbnail
from g4splat.job import layout
from g4splat.job.layout import TRAIN_CHECKPOINT_FILE as CHECKPOINT_FILE
from g4splat.job.layout import current_surfels_path
from g4splat.planes.files import ViewPlaneDepth
from g4splat.train.config import TrainConfig


def camera(name: str, eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, 1.0), size=(8, 6)) -> Camera:
    w, h = size
    w2c = look_at(np.array(eye, float), np.array(target, float), np.array([0.0, -1.0, 0.0]))
    return Camera(intrinsics_from_fov(w, h, 60.0), w, h, w2c, name=name)


def test_inpaint_record_round_trips_and_needs_its_files(tmp_path):
    view = files.SelectedView(camera(files.generated_name(2, 0)), "plane", 0.25)
    record = files.InpaintRecord(2, "mock", "rq-1", {"plane": 1, "ellipse": 3}, (view,), {"inpaint": 0.5})
    files.save_inpaint_record(tmp_path, record)
    assert files.load_inpaint_record(tmp_path, 2) is None, "the completions are not on disk yet"
    for kind in ("render.png", "completed.png"):
        files.save_png(files.view_file(tmp_path, 2, view.name, kind), np.zeros((6, 8, 3), np.uint8))
    mask = np.zeros((6, 8), bool)
    mask[2:4] = True
    files.save_png(files.view_file(tmp_path, 2, view.name, "mask.png"), mask)
    files.save_npy(files.view_file(tmp_path, 2, view.name, "depth.npy"), np.ones((6, 8)))
    loaded = files.load_inpaint_record(tmp_path, 2)
    assert loaded is not None and loaded.to_json() == record.to_json()
    np.testing.assert_array_equal(loaded.views[0].camera.world_to_camera, view.camera.world_to_camera)
    np.testing.assert_array_equal(files.read_mask(files.view_file(tmp_path, 2, view.name, "mask.png")), mask)
    assert files.view_file(tmp_path, 2, view.name, "mask.png").name == "loop2_000.mask.png"


def finish_loop(out, k):
    layout.loop_checkpoint(out, k).parent.mkdir(parents=True, exist_ok=True)
    layout.loop_checkpoint(out, k).write_bytes(b"x")
    files.save_loop_record(out, k, {"loop": k})


def test_the_newest_surfels_are_the_last_finished_loops(tmp_path):
    assert current_surfels_path(tmp_path) == tmp_path / CHECKPOINT_FILE
    finish_loop(tmp_path, 1)
    layout.loop_checkpoint(tmp_path, 2).parent.mkdir(parents=True)
    layout.loop_checkpoint(tmp_path, 2).write_bytes(b"x")  # no record: loop 2 did not finish
    assert current_surfels_path(tmp_path) == layout.loop_checkpoint(tmp_path, 1)
    finish_loop(tmp_path, 2)
    finish_loop(tmp_path, 10)
    assert layout.finished_loops(tmp_path) == [1, 2, 10]
    assert current_surfels_path(tmp_path) == layout.loop_checkpoint(tmp_path, 10)
    assert surfels_before(tmp_path, 1) == tmp_path / CHECKPOINT_FILE
    assert surfels_before(tmp_path, 3) == layout.loop_checkpoint(tmp_path, 2)


def test_plane_targets_lift_each_member_and_rank_by_points(tmp_path):
    # Two views look down +z at the wall z = 2; view a labels its left half plane 0, view b
    # its whole image plane 1; both local planes belong to global plane 7, and view b's top
    # row to global plane 3. A generated member without a camera is skipped.
    size = (8, 6)
    cams = {"a.png": camera("a.png", size=size), "b.png": camera("b.png", eye=(0.5, 0, 0), target=(0.5, 0, 1), size=size)}
    depth = np.full((6, 8), 2.0, np.float32)
    labels_a = np.full((6, 8), -1, np.int16)
    labels_a[:, :4] = 0
    labels_b = np.ones((6, 8), np.int16)
    labels_b[0] = 2

    def view(name, labels):
        return ViewPlaneDepth(name, labels, depth, np.zeros((6, 8, 3)), np.zeros((6, 8)), np.zeros((6, 8), np.uint8))

    depths = {"a.png": view("a.png", labels_a), "b.png": view("b.png", labels_b), "loop1_000.png": view("loop1_000.png", labels_b)}
    planes = [
        {"id": 3, "fitted": True, "normal": [0, 0, -1], "offset": -2.0, "centroid": [0, 0, 2], "members": [["b.png", 2]]},
        {"id": 5, "fitted": False, "normal": [1, 0, 0], "offset": 0.0, "centroid": [0, 0, 2], "members": [["a.png", 0]]},
        {"id": 7, "fitted": True, "normal": [0, 0, -1], "offset": -2.0, "centroid": [0, 0, 2],
         "members": [["a.png", 0], ["b.png", 1], ["loop1_000.png", 1]]},
    ]  # fmt: skip
    (tmp_path / "planes.json").write_text(json.dumps({"planes": planes}))
    targets = plane_targets(tmp_path, depths, cams, max_points=1000, seed=0)
    assert [t.plane_id for t in targets] == [7, 3], "unfitted planes are left out; the larger comes first"
    assert len(targets[0].points) == 6 * 4 + 5 * 8 and len(targets[1].points) == 8
    for target in targets:
        np.testing.assert_allclose(target.points[:, 2], 2.0, atol=1e-9)
    assert len(lift_plane_points(depths["a.png"], cams["a.png"], 0)) == 24
    capped = plane_targets(tmp_path, depths, cams, max_points=10, seed=0)
    assert [len(t.points) for t in capped] == [10, 8]
    assert set(map(tuple, capped[0].points)) <= set(map(tuple, targets[0].points))


def test_cameras_folder_lists_generated_views_after_the_training_ones(tmp_path):
    training = [camera("img_0.png"), camera("img_1.png", eye=(1, 0, 0))]
    image = tmp_path / "render.png"
    files.save_png(image, np.full((6, 8, 3), 200, np.uint8))
    generated = [GeneratedFrame(camera("loop1_000.png", eye=(0, 1, 0)), image)]
    folder = write_cameras(tmp_path / "cameras", training, None, generated)
    frames = json.loads((folder / "transforms.json").read_text())["frames"]
    assert [f["file_path"] for f in frames] == ["images/img_0.png", "images/img_1.png", "generated/loop1_000.png"]
    assert (folder / "generated" / "loop1_000.png").read_bytes() == image.read_bytes()
    model = read_colmap_model(folder)
    assert [c.name for c in model.cameras] == ["generated/loop1_000.png", "img_0.png", "img_1.png"]
    np.testing.assert_allclose(model.cameras[0].center, [0, 1, 0], atol=1e-9)


def test_thumbnails_keep_the_aspect_and_never_grow():
    image = np.zeros((100, 400, 3), np.uint8)
    assert thumbnail(image, 200).shape == (50, 200, 3)
    small = np.zeros((10, 20), np.uint8)
    assert thumbnail(small, 200) is small


def test_a_finetune_continues_without_densifying():
    train = TrainConfig(iterations=2000, densify_from=150, densify_until=1000, opacity_reset_interval=800)
    finetune = loop_train_config(train, GenerativeConfig(loop_iterations=600, loop_training=LoopTraining.FINETUNE))
    assert finetune.iterations == 600 and finetune.densify_until == 0
    retrain = loop_train_config(train, GenerativeConfig(loop_iterations=600, loop_training=LoopTraining.RETRAIN))
    assert retrain.iterations == 600 and (retrain.densify_from, retrain.densify_until) == (150, 1000)
    assert retrain.opacity_reset_interval == 800
    with pytest.raises(ValueError):
        loop_train_config(train, GenerativeConfig(loop_iterations=0))
