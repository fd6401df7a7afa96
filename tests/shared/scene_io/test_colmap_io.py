from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from g4splat_shared.camera import Camera, CameraModel, Distortion
from g4splat_shared.scene_io.colmap import (
    ColmapModel,
    SparsePoints,
    read_colmap_model,
    write_colmap_binary,
    write_colmap_text,
)
from g4splat_shared.scene_io.undistort import distort_normalized
from scene_io_factories import assert_same_camera, random_camera, random_sparse_model

WRITERS = {"txt": write_colmap_text, "bin": write_colmap_binary}


def model_names_in(folder: Path, ext: str) -> set[str]:
    if ext == "txt":
        lines = (folder / "cameras.txt").read_text().splitlines()
        return {line.split()[1] for line in lines if line and not line.startswith("#")}
    pycolmap = pytest.importorskip("pycolmap")
    return {cam.model.name for cam in pycolmap.Reconstruction(str(folder)).cameras.values()}


@pytest.mark.parametrize("ext", ["txt", "bin"])
@pytest.mark.parametrize("model", list(CameraModel))
def test_round_trip_every_camera_model(tmp_path: Path, ext: str, model: CameraModel) -> None:
    rng = np.random.default_rng([list(WRITERS).index(ext), list(CameraModel).index(model)])
    cameras = [random_camera(rng, model, f"img_{i:03d}.jpg") for i in (3, 0, 2, 1)]
    points, observations, keypoints = random_sparse_model(rng, cameras)

    WRITERS[ext](tmp_path, cameras, points, observations, keypoints)
    model_read = read_colmap_model(tmp_path)

    assert [c.name for c in model_read.cameras] == sorted(c.name for c in cameras)
    by_name = {c.name: c for c in cameras}
    for cam in model_read.cameras:
        assert_same_camera(cam, by_name[cam.name])
        np.testing.assert_array_equal(model_read.observations[cam.name], observations[cam.name])
        np.testing.assert_allclose(model_read.keypoints[cam.name], keypoints[cam.name],
                                   atol=1e-9, rtol=0)
    np.testing.assert_array_equal(model_read.points.ids, points.ids)
    np.testing.assert_allclose(model_read.points.xyz, points.xyz, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(model_read.points.rgb, points.rgb)
    np.testing.assert_allclose(model_read.points.error, points.error, atol=1e-9, rtol=0)
    assert model_names_in(tmp_path, ext) == {model.value}


def test_binary_wins_and_text_and_binary_agree(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    cameras = [random_camera(rng, CameraModel.OPENCV, f"{i}.png") for i in range(3)]
    points, observations, keypoints = random_sparse_model(rng, cameras)
    write_colmap_text(tmp_path, cameras, points, observations, keypoints)
    write_colmap_binary(tmp_path, cameras[:2])
    assert len(read_colmap_model(tmp_path).cameras) == 2
    for f in ("cameras.bin", "images.bin", "points3D.bin"):
        (tmp_path / f).unlink()
    assert len(read_colmap_model(tmp_path).cameras) == 3


def test_identical_intrinsics_share_one_colmap_camera(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    base = random_camera(rng, CameraModel.PINHOLE, "a.jpg")
    other = random_camera(rng, CameraModel.PINHOLE, "c.jpg")
    cams = [base, Camera(base.K, base.width, base.height, other.world_to_camera, "b.jpg"), other]
    write_colmap_text(tmp_path, cams)
    text = (tmp_path / "cameras.txt").read_text()
    lines = [line for line in text.splitlines() if not line.startswith("#")]
    assert len(lines) == 2
    images = [line.split() for line in (tmp_path / "images.txt").read_text().splitlines()
              if line and not line.startswith("#")]
    camera_of = {fields[9]: fields[8] for fields in images}
    assert camera_of["a.jpg"] == camera_of["b.jpg"] != camera_of["c.jpg"]


def test_colmap_half_pixel_convention_on_a_known_point(tmp_path: Path) -> None:
    # 100x80 image, f = 100, principal point at the image centre (50, 40) in COLMAP's
    # convention, i.e. between the pixel centres 49 and 50 (OpenCV (49.5, 39.5)).
    # The point (0, 0, 5) seen by the identity pose projects to that centre.
    (tmp_path / "cameras.txt").write_text("1 SIMPLE_PINHOLE 100 80 100 50 40\n")
    (tmp_path / "images.txt").write_text(
        "# comment\n1 1 0 0 0 0 0 0 1 center.png\n50 40 7 10.5 20.5 -1\n"
    )
    (tmp_path / "points3D.txt").write_text("7 0 0 5 255 0 0 0.25 1 0\n")

    model = read_colmap_model(tmp_path)

    cam = model.cameras[0]
    assert (cam.cx, cam.cy) == (49.5, 39.5)
    uv, depth = cam.project(model.points.xyz)
    np.testing.assert_allclose(uv[0], [49.5, 39.5])
    assert depth[0] == 5.0
    # The unmatched keypoint (-1) is dropped; the matched one is shifted like the camera.
    np.testing.assert_array_equal(model.observations["center.png"], [7])
    np.testing.assert_allclose(model.keypoints["center.png"], [[49.5, 39.5]])

    write_colmap_text(tmp_path / "out", model.cameras, model.points, model.observations,
                      model.keypoints)
    written = (tmp_path / "out" / "cameras.txt").read_text()
    assert "1 SIMPLE_PINHOLE 100 80 100.0 50.0 40.0" in written
    assert "50.0 40.0 7" in (tmp_path / "out" / "images.txt").read_text()


def test_pycolmap_projects_where_our_camera_does(tmp_path: Path) -> None:
    """Independent check of the 0.5 px shift, the pose and the distortion model."""
    pycolmap = pytest.importorskip("pycolmap")
    rng = np.random.default_rng(3)
    cameras = [random_camera(rng, m, f"{m.value}.jpg") for m in CameraModel]
    write_colmap_binary(tmp_path, cameras)
    rec = pycolmap.Reconstruction(str(tmp_path))
    ours = {c.name: c for c in cameras}

    for image in rec.images.values():
        cam = ours[image.name]
        pts_cam = np.column_stack([rng.uniform(-0.3, 0.3, size=(20, 2)), np.ones(20)])
        pts_world = (pts_cam - cam.t) @ cam.R
        pose = image.cam_from_world()
        np.testing.assert_allclose(pose.matrix(), cam.world_to_camera[:3], atol=1e-12)
        expected = distort_normalized(pts_cam[:, :2], cam.distortion or Distortion())
        expected = expected * [cam.fx, cam.fy] + [cam.cx, cam.cy]
        theirs = rec.cameras[image.camera_id].img_from_cam(pose * pts_world)
        np.testing.assert_allclose(theirs - 0.5, expected, atol=1e-6)


def test_reads_what_pycolmap_writes(tmp_path: Path) -> None:
    pycolmap = pytest.importorskip("pycolmap")
    rng = np.random.default_rng(4)
    cameras = [random_camera(rng, CameraModel.RADIAL, f"v{i}.jpg") for i in range(3)]
    points, observations, keypoints = random_sparse_model(rng, cameras, num_points=10)
    write_colmap_binary(tmp_path / "ours", cameras, points, observations, keypoints)
    rec = pycolmap.Reconstruction(str(tmp_path / "ours"))
    for fmt, write in (("bin", rec.write), ("txt", rec.write_text)):
        folder = tmp_path / f"pycolmap_{fmt}"
        folder.mkdir()
        write(str(folder))
        model = read_colmap_model(folder)
        for cam in model.cameras:
            assert_same_camera(cam, next(c for c in cameras if c.name == cam.name))
            order = np.argsort(observations[cam.name])
            np.testing.assert_array_equal(np.sort(model.observations[cam.name]),
                                          observations[cam.name][order])
        assert sorted(model.points.ids.tolist()) == sorted(points.ids.tolist())


def test_text_names_with_spaces_and_images_without_points(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    cams = [random_camera(rng, CameraModel.PINHOLE, n) for n in ("my photo 1.jpg", "b.jpg")]
    write_colmap_text(tmp_path, cams)
    model = read_colmap_model(tmp_path)
    assert [c.name for c in model.cameras] == ["b.jpg", "my photo 1.jpg"]
    assert len(model.points) == 0
    assert all(len(v) == 0 for v in model.observations.values())
    assert all(v.shape == (0, 2) for v in model.keypoints.values())


def test_missing_points3d_gives_empty_points(tmp_path: Path) -> None:
    rng = np.random.default_rng(6)
    write_colmap_binary(tmp_path, [random_camera(rng, CameraModel.PINHOLE, "a.jpg")])
    (tmp_path / "points3D.bin").unlink()
    model = read_colmap_model(tmp_path)
    assert isinstance(model, ColmapModel) and len(model.points) == 0


def test_bad_inputs_raise_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a COLMAP model"):
        read_colmap_model(tmp_path)
    (tmp_path / "cameras.txt").write_text("1 OPENCV_FISHEYE 10 10 1 1 5 5 0 0 0 0\n")
    (tmp_path / "images.txt").write_text("")
    with pytest.raises(ValueError, match="unsupported COLMAP camera model 'OPENCV_FISHEYE'"):
        read_colmap_model(tmp_path)
    (tmp_path / "cameras.txt").write_text("1 FULL_OPENCV 10 10 1 1 5 5 0 0 0 0 0 0.1 0 0\n")
    (tmp_path / "images.txt").write_text("1 1 0 0 0 0 0 0 1 a.jpg\n\n")
    with pytest.raises(ValueError, match="rational"):
        read_colmap_model(tmp_path)
    (tmp_path / "cameras.txt").write_text("1 PINHOLE 10 10 1 1 5\n")
    with pytest.raises(ValueError, match="takes 4 parameters"):
        read_colmap_model(tmp_path)

    rng = np.random.default_rng(7)
    cam = random_camera(rng, CameraModel.PINHOLE, "a.jpg")
    points = SparsePoints(xyz=np.zeros((1, 3)), rgb=np.zeros((1, 3)), error=np.zeros(1), ids=[5])
    with pytest.raises(ValueError, match="together"):
        write_colmap_text(tmp_path / "w", [cam], points, observations={"a.jpg": np.array([5])})
    with pytest.raises(ValueError, match="not in points"):
        write_colmap_text(tmp_path / "w", [cam], points, {"a.jpg": np.array([6])},
                          {"a.jpg": np.zeros((1, 2))})
    with pytest.raises(ValueError, match="name"):
        write_colmap_binary(tmp_path / "w", [Camera(cam.K, 10, 10, np.eye(4))])
    skewed = cam.K.copy()
    skewed[0, 1] = 1.0
    with pytest.raises(ValueError, match="skewed"):
        write_colmap_binary(tmp_path / "w", [Camera(skewed, 10, 10, np.eye(4), "s.jpg")])
    with pytest.raises(ValueError, match="unique"):
        SparsePoints(xyz=np.zeros((2, 3)), rgb=np.zeros((2, 3)), error=np.zeros(2), ids=[1, 1])


def test_truncated_binary_file_is_reported(tmp_path: Path) -> None:
    rng = np.random.default_rng(8)
    cameras = [random_camera(rng, CameraModel.OPENCV, "a.jpg")]
    points, observations, keypoints = random_sparse_model(rng, cameras)
    write_colmap_binary(tmp_path, cameras, points, observations, keypoints)
    data = (tmp_path / "images.bin").read_bytes()
    (tmp_path / "images.bin").write_bytes(data[: len(data) - 5])
    with pytest.raises(ValueError, match="truncated"):
        read_colmap_model(tmp_path)
