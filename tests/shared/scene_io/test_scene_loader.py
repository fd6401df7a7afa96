from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from g4splat_shared.camera import CameraModel
from g4splat_shared.scene_io.colmap import write_colmap_binary, write_colmap_text
from g4splat_shared.scene_io.images import oriented_size
from g4splat_shared.scene_io.scene import load_scene
from g4splat_shared.scene_io.split import Split, write_split
from g4splat_shared.scene_io.transforms_json import write_transforms_json
from PIL import Image
from scene_io_factories import assert_same_camera, random_camera, random_sparse_model

EXIF_ORIENTATION = 0x0112


def make_images(root: Path, names: list[str], size: tuple[int, int] = (64, 48)) -> None:
    (root / "images").mkdir(parents=True)
    rng = np.random.default_rng(0)
    for name in names:
        pixels = rng.integers(0, 256, size=(size[1], size[0], 3), dtype=np.uint8)
        Image.fromarray(pixels).save(root / "images" / name)


def cameras_for(names: list[str], size: tuple[int, int] = (64, 48)):
    rng = np.random.default_rng(1)
    return [
        replace(random_camera(rng, CameraModel.OPENCV, n).resized(*size), name=n) for n in names
    ]


def test_unposed_scene(tmp_path: Path) -> None:
    make_images(tmp_path, ["b.png", "a.jpg", "C.JPG"])
    (tmp_path / "images" / "notes.txt").write_text("not an image")

    scene = load_scene(tmp_path)

    assert scene.image_names == ["C.JPG", "a.jpg", "b.png"]
    assert scene.cameras is None and scene.points is None and scene.split is None
    assert scene.gt_mesh_path is None and scene.gt_depth_dir is None
    assert scene.metadata == {}
    assert scene.train_names() == scene.image_names and scene.test_names() == []
    image = scene.read_image("b.png")
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(image, np.asarray(Image.open(tmp_path / "images" / "b.png")))
    assert scene.read_gt_depth("b.png") is None
    with pytest.raises(KeyError):
        scene.image_path("missing.png")


@pytest.mark.parametrize("writer", [write_colmap_text, write_colmap_binary])
def test_colmap_scene_wins_over_transforms(tmp_path: Path, writer) -> None:
    names = ["0.jpg", "1.jpg", "2.jpg"]
    make_images(tmp_path, names)
    cameras = cameras_for(names + ["not_shipped.jpg"])
    points, obs, kps = random_sparse_model(np.random.default_rng(2), cameras)
    writer(tmp_path / "sparse" / "0", cameras, points, obs, kps)
    write_transforms_json(tmp_path / "transforms.json", cameras_for(["0.jpg"]))

    scene = load_scene(tmp_path)

    assert sorted(scene.cameras) == names
    for cam in cameras[:3]:
        assert_same_camera(scene.cameras[cam.name], cam)
    np.testing.assert_array_equal(scene.points.ids, points.ids)


def test_transforms_scene(tmp_path: Path) -> None:
    names = ["a.png", "b.png"]
    make_images(tmp_path, names)
    cameras = cameras_for(names)
    write_transforms_json(tmp_path / "transforms.json", cameras)

    scene = load_scene(tmp_path)

    assert scene.points is None
    for cam in cameras:
        assert_same_camera(scene.cameras[cam.name], cam)


def test_split_metadata_and_ground_truth(tmp_path: Path) -> None:
    make_images(tmp_path, ["a.png", "b.png", "c.png"])
    write_split(tmp_path / "split.json", Split(train=["c.png", "a.png"], test=["b.png"]))
    (tmp_path / "scene.json").write_text(json.dumps({"scale": "metres", "up": [0, 0, 1]}))
    (tmp_path / "gt" / "depth").mkdir(parents=True)
    (tmp_path / "gt" / "mesh.ply").write_text("ply\n")
    depth = np.full((48, 64), 2.5, np.float32)
    depth[0, 0] = np.nan
    np.save(tmp_path / "gt" / "depth" / "a.npy", depth)

    scene = load_scene(tmp_path)

    assert scene.train_names() == ["c.png", "a.png"] and scene.test_names() == ["b.png"]
    assert scene.metadata == {"scale": "metres", "up": [0, 0, 1]}
    assert scene.gt_mesh_path == tmp_path / "gt" / "mesh.ply"
    gt = scene.read_gt_depth("a.png")
    assert gt.dtype == np.float32 and gt[0, 0] == 0.0 and gt[1, 1] == 2.5
    assert scene.read_gt_depth("b.png") is None


def test_other_split_file(tmp_path: Path) -> None:
    make_images(tmp_path, ["a.png", "b.png"])
    write_split(tmp_path / "split_2views.json", Split(train=["a.png", "b.png"]))
    assert load_scene(tmp_path).split is None
    assert load_scene(tmp_path, split_file="split_2views.json").train_names() == ["a.png", "b.png"]


def test_exif_orientation_is_honoured(tmp_path: Path) -> None:
    (tmp_path / "images").mkdir()
    pixels = np.zeros((48, 64, 3), np.uint8)
    pixels[:8] = 255  # a white band along the top of the stored pixels
    exif = Image.Exif()
    exif[EXIF_ORIENTATION] = 6  # display rotated 90 degrees clockwise
    Image.fromarray(pixels).save(tmp_path / "images" / "r.jpg", exif=exif, quality=100)

    assert oriented_size(tmp_path / "images" / "r.jpg") == (48, 64)
    image = load_scene(tmp_path).read_image("r.jpg")
    assert image.shape == (64, 48, 3)
    # After the clockwise turn the stored top band is the right-hand band.
    assert image[:, -8:].mean() > 200 and image[:, :-8].mean() < 50

    write_transforms_json(tmp_path / "transforms.json", cameras_for(["r.jpg"], size=(48, 64)))
    assert load_scene(tmp_path).cameras["r.jpg"].width == 48
    write_transforms_json(tmp_path / "transforms.json", cameras_for(["r.jpg"], size=(64, 48)))
    with pytest.raises(ValueError, match="EXIF orientation applied"):
        load_scene(tmp_path)


def test_invalid_scenes(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        load_scene(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="no images/ folder"):
        load_scene(tmp_path)
    (tmp_path / "images").mkdir()
    with pytest.raises(ValueError, match="holds no .jpg or .png"):
        load_scene(tmp_path)
    Image.new("RGB", (64, 48)).save(tmp_path / "images" / "a.png")
    (tmp_path / "split.json").write_text('{"train": ["a.png"], "test": ["gone.png"]}')
    with pytest.raises(ValueError, match="gone.png"):
        load_scene(tmp_path)
    (tmp_path / "split.json").unlink()
    write_colmap_text(tmp_path / "sparse" / "0", cameras_for(["other.png"]))
    with pytest.raises(ValueError, match="none of its 1 image names"):
        load_scene(tmp_path)
    write_colmap_text(tmp_path / "sparse" / "0", cameras_for(["a.png"], size=(32, 24)))
    with pytest.raises(ValueError, match="is 64x48 .* camera is 32x24"):
        load_scene(tmp_path)
    write_colmap_text(tmp_path / "sparse" / "0", cameras_for(["a.png"]))
    (tmp_path / "scene.json").write_text("[1]")
    with pytest.raises(ValueError, match="expected a JSON object"):
        load_scene(tmp_path)


def test_instant_ngp_fox_scene(shared_data: Path) -> None:
    scene = load_scene(shared_data / "instant_ngp_fox")
    assert len(scene.image_names) == 50 and sorted(scene.cameras) == scene.image_names
    image = scene.read_image(scene.image_names[0])
    assert image.shape == (1920, 1080, 3)
