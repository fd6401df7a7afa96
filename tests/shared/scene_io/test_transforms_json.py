from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from g4splat_shared.camera import Camera, CameraModel, look_at
from g4splat_shared.scene_io.transforms_json import read_transforms_json, write_transforms_json
from PIL import Image
from scene_io_factories import assert_same_camera, random_camera


def write_json(path: Path, obj: dict) -> Path:
    path.write_text(json.dumps(obj))
    return path


@pytest.mark.parametrize("shared_intrinsics", [True, False])
def test_round_trip(tmp_path: Path, shared_intrinsics: bool) -> None:
    rng = np.random.default_rng(10)
    first = random_camera(rng, CameraModel.FULL_OPENCV, "a.jpg")
    cameras = [first]
    for name in ("c.jpg", "b.jpg"):
        other = random_camera(rng, CameraModel.OPENCV, name)
        cameras.append(replace(first, name=name, world_to_camera=other.world_to_camera)
                       if shared_intrinsics else other)
    path = tmp_path / "transforms.json"

    write_transforms_json(path, cameras, image_dir="rgb")
    frames = read_transforms_json(path, skip_missing_images=False)

    meta = json.loads(path.read_text())
    assert ("fl_x" in meta) == shared_intrinsics
    assert all(("fl_x" in f) != shared_intrinsics for f in meta["frames"])
    assert [f.camera.name for f in frames] == ["a.jpg", "c.jpg", "b.jpg"]
    for frame, cam in zip(frames, cameras):
        assert_same_camera(frame.camera, cam)
        assert frame.image_path == (tmp_path / "rgb" / cam.name).resolve()


def test_opengl_camera_looks_down_minus_z(tmp_path: Path) -> None:
    # Identity camera-to-world in OpenGL axes: the camera sits at the origin, looks along
    # world -z, and world +y is up in the image.
    path = write_json(tmp_path / "transforms.json", {
        "fl_x": 100.0, "fl_y": 100.0, "cx": 50.0, "cy": 40.0, "w": 100, "h": 80,
        "frames": [{"file_path": "images/a.png", "transform_matrix": np.eye(4).tolist()}],
    })
    cam = read_transforms_json(path, skip_missing_images=False)[0].camera

    np.testing.assert_allclose(cam.center, [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(cam.R[2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(cam.R[1], [0, -1, 0], atol=1e-12)
    # The file's principal point (50, 40) is the image centre in COLMAP's pixel convention.
    assert (cam.cx, cam.cy) == (49.5, 39.5)
    uv, depth = cam.project(np.array([[0.0, 0.0, -2.0], [0.0, 1.0, -2.0], [1.0, 0.0, -2.0]]))
    np.testing.assert_allclose(depth, [2.0, 2.0, 2.0])
    np.testing.assert_allclose(uv[0], [49.5, 39.5])
    assert uv[1, 1] < 39.5 and uv[2, 0] > 49.5


def test_posed_camera_matches_look_at(tmp_path: Path) -> None:
    eye, target = np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.5, 0.0])
    cam = Camera(np.array([[80.0, 0, 31.5], [0, 80.0, 23.5], [0, 0, 1]]), 64, 48,
                 look_at(eye, target, up=np.array([0.0, 0.0, 1.0])), "v.jpg")
    path = tmp_path / "t.json"
    write_transforms_json(path, [cam])
    c2w_gl = np.array(json.loads(path.read_text())["frames"][0]["transform_matrix"])
    # OpenGL's camera looks along its -z column and has its +y column pointing up.
    forward = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(c2w_gl[:3, 3], eye, atol=1e-12)
    np.testing.assert_allclose(-c2w_gl[:3, 2], forward, atol=1e-12)
    assert c2w_gl[2, 1] > 0.0


def test_nerf_synthetic_style_file(tmp_path: Path) -> None:
    (tmp_path / "train").mkdir()
    Image.new("RGB", (40, 30)).save(tmp_path / "train" / "r_0.png")
    angle = 0.69
    path = write_json(tmp_path / "transforms_train.json", {
        "camera_angle_x": angle,
        "frames": [
            {"file_path": "./train/r_0", "transform_matrix": np.eye(4).tolist()},
            {"file_path": "./train/r_1", "transform_matrix": np.eye(4).tolist()},
        ],
    })
    frames = read_transforms_json(path)

    assert len(frames) == 1
    cam = frames[0].camera
    assert cam.name == "r_0.png" and frames[0].image_path == tmp_path / "train" / "r_0.png"
    assert (cam.width, cam.height) == (40, 30)
    assert cam.fx == pytest.approx(20.0 / math.tan(angle / 2)) and cam.fy == cam.fx
    assert (cam.cx, cam.cy) == (19.5, 14.5)
    assert cam.distortion is None


def test_per_frame_intrinsics_override(tmp_path: Path) -> None:
    path = write_json(tmp_path / "transforms.json", {
        "fl_x": 100.0, "w": 100, "h": 80, "k1": 0.1,
        "frames": [
            {"file_path": "a.jpg", "transform_matrix": np.eye(4).tolist()},
            {"file_path": "b.jpg", "fl_x": 120.0, "k1": 0.0,
             "transform_matrix": np.eye(4).tolist()},
        ],
    })
    a, b = (f.camera for f in read_transforms_json(path, skip_missing_images=False))
    assert (a.fx, a.fy, a.distortion.k1) == (100.0, 100.0, 0.1)
    assert (b.fx, b.distortion) == (120.0, None)


GOOD_INTRINSICS = {"fl_x": 100.0, "w": 100, "h": 80, "camera_model": "OPENCV"}


@pytest.mark.parametrize(
    ("intrinsics", "matrix", "message"),
    [
        ({**GOOD_INTRINSICS, "camera_model": "OPENCV_FISHEYE"}, np.eye(4), "not a perspective"),
        ({"w": 100, "h": 80}, np.eye(4), "neither fl_x nor camera_angle_x"),
        (GOOD_INTRINSICS, np.diag([2.0, 2.0, 2.0, 1.0]), "not a rigid"),
        (GOOD_INTRINSICS, np.diag([1.0, 1.0, -1.0, 1.0]), "not a rigid"),
        (GOOD_INTRINSICS, np.eye(3), "4x4 or 3x4"),
    ],
)
def test_invalid_files(tmp_path: Path, intrinsics: dict, matrix: np.ndarray, message: str) -> None:
    meta = {**intrinsics, "frames": [{"file_path": "a.jpg", "transform_matrix": matrix.tolist()}]}
    path = write_json(tmp_path / "transforms.json", meta)
    with pytest.raises(ValueError, match=message):
        read_transforms_json(path, skip_missing_images=False)


def test_instant_ngp_fox(shared_data: Path) -> None:
    frames = read_transforms_json(shared_data / "instant_ngp_fox" / "transforms.json")

    # The file lists 67 frames; the published repository ships 50 of their images.
    assert len(frames) == 50
    for frame in frames:
        cam = frame.camera
        assert frame.image_path.exists()
        assert (cam.width, cam.height) == (1080, 1920)
        assert (cam.fx, cam.fy) == (1375.52, 1374.49)
        assert cam.cx == pytest.approx(554.558 - 0.5) and cam.cy == pytest.approx(965.268 - 0.5)
        assert cam.distortion is not None and cam.distortion.k1 == pytest.approx(0.0578421)
        with Image.open(frame.image_path) as im:
            assert im.size == (cam.width, cam.height)

    # The photos circle the fox head: the point nearest to every optical axis is in front of
    # every camera and projects into the central half of every image.
    centers = np.array([f.camera.center for f in frames])
    axes = np.array([f.camera.R[2] for f in frames])
    normal = sum(np.eye(3) - np.outer(d, d) for d in axes)
    rhs = sum((np.eye(3) - np.outer(d, d)) @ c for c, d in zip(centers, axes))
    focus = np.linalg.solve(normal, rhs)
    for frame in frames:
        uv, depth = frame.camera.project(focus[None])
        assert depth[0] > 0
        assert 0.25 < uv[0, 0] / frame.camera.width < 0.75
        assert 0.25 < uv[0, 1] / frame.camera.height < 0.75
