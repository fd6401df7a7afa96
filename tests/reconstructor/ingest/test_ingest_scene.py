from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from g4splat_shared.camera import Distortion
from g4splat_shared.scene_io import (
    SparsePoints,
    load_scene,
    read_colmap_model,
    write_colmap_text,
    write_transforms_json,
)
from g4splat_shared.scene_io.undistort import distort_normalized
from ingest_helpers import job, texture
from PIL import Image
from scipy import ndimage

from fixtures import box_room
from g4splat.ingest.stage import IngestStage
from g4splat.job.layout import INGESTED_SCENE_DIR

DISTORTION = Distortion(k1=-0.12, k2=0.03, p1=0.002, p2=-0.001)


def ingest(input_path, out_dir, **ingest_config):
    ctx = job(input_path, out_dir, ingest=ingest_config)
    return IngestStage().run(ctx), out_dir / INGESTED_SCENE_DIR


def raw_projection(camera, points):
    """Pixels of world `points` [N, 3] in the distorted image of `camera`."""
    cam = points @ camera.R.T + camera.t
    xy = distort_normalized(cam[:, :2] / cam[:, 2:], camera.distortion)
    return xy * [camera.fx, camera.fy] + [camera.cx, camera.cy]


@pytest.fixture(scope="module")
def box_scene(tmp_path_factory):
    return box_room.write_scene(tmp_path_factory.mktemp("box"), count=6, width=160, height=120, train=2)


@pytest.fixture(scope="module")
def distorted_scene(tmp_path_factory):
    """A scene whose cameras have lens distortion, with points3D and their observed keypoints."""
    root = tmp_path_factory.mktemp("distorted")
    cams = [replace(c, distortion=DISTORTION) for c in box_room.orbit_cameras(3, 160, 120)]
    (root / "images").mkdir()
    for i, cam in enumerate(cams):
        smooth = ndimage.gaussian_filter(texture(i, 160, 120).astype(float), (1, 1, 0)).astype(np.uint8)
        Image.fromarray(smooth).save(root / "images" / cam.name)
    rng = np.random.default_rng(0)
    points = rng.uniform(box_room.LO + 0.2, box_room.HI - 0.2, (3000, 3))
    observations, keypoints = {}, {}
    for cam in cams:
        _, z = cam.project(points)
        uv = raw_projection(cam, points)
        seen = (z > 0.3) & (uv[:, 0] > 5) & (uv[:, 0] < 154) & (uv[:, 1] > 5) & (uv[:, 1] < 114)
        observations[cam.name], keypoints[cam.name] = np.flatnonzero(seen) + 1, uv[seen]
    sparse = SparsePoints(xyz=points, rgb=np.zeros((3000, 3), np.uint8), error=np.zeros(3000), ids=np.arange(1, 3001))
    write_colmap_text(root / "sparse" / "0", cams, sparse, observations, keypoints)
    return root, cams, points


def test_a_posed_scene_is_resized_with_its_cameras_and_ground_truth(box_scene, tmp_path):
    summary, scene_dir = ingest(box_scene, tmp_path, max_image_size=80)
    assert summary["posed"] and summary["pose_source"] == "sparse/0" and summary["resized"] == 6
    before, after = load_scene(box_scene), load_scene(scene_dir)
    assert after.split == before.split and after.gt_mesh_path is not None
    for name, cam in after.cameras.items():
        original = before.cameras[name]
        assert (cam.width, cam.height) == (80, 60)
        expected = original.K[:2] / 2
        expected[:, 2] = (original.K[:2, 2] + 0.5) / 2 - 0.5  # pixel centres stay pixel centres
        np.testing.assert_allclose(cam.K[:2], expected)
        np.testing.assert_allclose(cam.world_to_camera, original.world_to_camera, atol=1e-9)
        depth, full = after.read_gt_depth(name), before.read_gt_depth(name)
        assert depth.shape == (60, 80)
        np.testing.assert_allclose(depth, full[::2, ::2], atol=0.05 * full.max())


def test_distortion_is_removed_from_images_cameras_and_keypoints(distorted_scene, tmp_path):
    root, cams, points = distorted_scene
    summary, scene_dir = ingest(root, tmp_path, max_image_size=120)
    assert summary["undistorted"] == 3 and summary["resized"] == 3
    model = read_colmap_model(scene_dir / "sparse" / "0")
    by_id = {int(i): k for k, i in enumerate(model.points.ids)}
    for cam in model.cameras:
        assert cam.distortion is None and (cam.width, cam.height) == (120, 90)
        ids = model.observations[cam.name]
        assert len(ids) > 50
        uv, _ = cam.project(points[[by_id[int(i)] for i in ids]])
        np.testing.assert_allclose(model.keypoints[cam.name], uv, atol=1e-3)


def test_undistorted_pixels_show_what_the_raw_image_showed(distorted_scene, tmp_path):
    root, cams, points = distorted_scene
    _, scene_dir = ingest(root, tmp_path, max_image_size=1000)
    scene = load_scene(scene_dir)
    for raw in cams:
        pinhole = scene.cameras[raw.name]
        uv, z = pinhole.project(points)
        inside = (z > 0.3) & (uv[:, 0] > 2) & (uv[:, 0] < 157) & (uv[:, 1] > 2) & (uv[:, 1] < 117)
        ingested = scene.read_image(raw.name).astype(float)
        original = np.asarray(Image.open(root / "images" / raw.name)).astype(float)

        def sample(image, pixels):
            return np.stack(
                [ndimage.map_coordinates(image[..., c], [pixels[:, 1], pixels[:, 0]], order=1) for c in range(3)], 1
            )

        truth = sample(original, raw_projection(raw, points[inside]))
        error = np.abs(sample(ingested, uv[inside]) - truth).mean()
        ignoring_distortion = np.abs(sample(original, uv[inside]) - truth).mean()
        assert error < 2.0 and error < ignoring_distortion / 3


def test_transforms_json_scenes_become_a_pinhole_colmap_model(tmp_path):
    root = tmp_path / "nerf"
    cams = [replace(c, distortion=DISTORTION) for c in box_room.orbit_cameras(3, 64, 48)]
    (root / "images").mkdir(parents=True)
    for i, cam in enumerate(cams):
        Image.fromarray(texture(i, 64, 48)).save(root / "images" / cam.name)
    write_transforms_json(root / "transforms.json", cams)
    summary, scene_dir = ingest(root, tmp_path / "out")
    assert summary["pose_source"] == "transforms.json" and summary["undistorted"] == 3
    scene = load_scene(scene_dir)
    assert (scene_dir / "sparse" / "0" / "cameras.txt").exists()
    for cam in cams:
        got = scene.cameras[cam.name]
        assert got.distortion is None
        np.testing.assert_allclose(got.world_to_camera, cam.world_to_camera, atol=1e-6)
