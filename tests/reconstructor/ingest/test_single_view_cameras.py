"""The single photo's camera and the paths of the views generated around it."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, rigid_inverse
from PIL import Image

from g4splat.ingest.single_view.camera_path import generated_cameras, orbit_cameras, path_centre, spiral_cameras
from g4splat.ingest.single_view.config import CameraPath, SingleViewConfig
from g4splat.ingest.single_view.intrinsics import photo_intrinsics

_EXIF_IFD, _FOCAL_35MM, _FOCAL_MM, _FOCAL_PLANE_X_RES, _FOCAL_PLANE_UNIT = 0x8769, 0xA405, 0x920A, 0xA20E, 0xA210


def _photo_camera(width: int = 64, height: int = 48) -> Camera:
    K = np.array([[50.0, 0, (width - 1) / 2], [0, 50.0, (height - 1) / 2], [0, 0, 1]])
    return Camera(K=K, width=width, height=height, world_to_camera=np.eye(4), name="photo.png")


def _centre_in_view(camera: Camera, centre: np.ndarray) -> np.ndarray:
    p = camera.world_to_camera[:3, :3] @ centre + camera.world_to_camera[:3, 3]
    return p


def test_orbit_goes_round_the_centre_looking_at_it():
    photo = _photo_camera()
    cameras = orbit_cameras(photo, 8, distance=2.0, degrees=360.0)
    centre = path_centre(photo, 2.0)

    np.testing.assert_allclose(centre, [0, 0, 2.0])
    assert [c.name for c in cameras] == [f"view_{i:03d}" for i in range(1, 9)]
    positions = np.array([rigid_inverse(c.world_to_camera)[:3, 3] for c in cameras])
    np.testing.assert_allclose(np.linalg.norm(positions - centre, axis=1), 2.0, atol=1e-9)
    np.testing.assert_allclose(positions[:, 1], 0.0, atol=1e-9)  # about the photo's up axis
    for camera in cameras:
        p = _centre_in_view(camera, centre)
        np.testing.assert_allclose(p[:2], 0.0, atol=1e-9)
        assert p[2] == pytest.approx(2.0)
        np.testing.assert_allclose(camera.world_to_camera[1, :3], [0, 1, 0], atol=1e-9)  # image down = world down
    angles = np.degrees(np.arctan2(positions[:, 0] - centre[0], centre[2] - positions[:, 2])) % 360
    np.testing.assert_allclose(np.sort(angles), 360.0 * np.arange(1, 9) / 9, atol=1e-6)
    assert not np.any(np.all(np.isclose(positions, 0.0), axis=1)), "the photo's own position is not generated"


def test_partial_orbit_ends_at_its_arc():
    cameras = orbit_cameras(_photo_camera(), 4, distance=1.0, degrees=90.0)
    last = rigid_inverse(cameras[-1].world_to_camera)[:3, 3]
    np.testing.assert_allclose(np.abs(last), [1.0, 0.0, 1.0], atol=1e-9)


def test_spiral_stays_near_the_photo_and_looks_at_the_centre():
    photo = _photo_camera()
    cameras = spiral_cameras(photo, 10, distance=2.0, radius_fraction=0.25)
    positions = np.array([rigid_inverse(c.world_to_camera)[:3, 3] for c in cameras])
    assert np.linalg.norm(positions, axis=1).max() <= 2 * 0.5 * 1.2
    assert len({tuple(np.round(p, 6)) for p in positions}) == 10
    for camera in cameras:
        p = _centre_in_view(camera, np.array([0, 0, 2.0]))
        np.testing.assert_allclose(p[:2], 0.0, atol=1e-9)


def test_config_picks_the_path():
    photo = _photo_camera()
    orbit = generated_cameras(photo, SingleViewConfig(views=3))
    spiral = generated_cameras(photo, SingleViewConfig(views=3, path=CameraPath.SPIRAL))
    assert len(orbit) == len(spiral) == 3
    assert not np.allclose(orbit[0].world_to_camera, spiral[0].world_to_camera)


def test_intrinsics_from_exif_35mm_focal_length(tmp_path):
    path = tmp_path / "p.jpg"
    exif = Image.Exif()
    exif.get_ifd(_EXIF_IFD)[_FOCAL_35MM] = 26
    Image.new("RGB", (400, 300)).save(path, exif=exif.tobytes())
    got = photo_intrinsics(path, 200, 150, default_fov_degrees=54.0)

    assert got.source == "exif_35mm"
    assert got.K[0, 0] == pytest.approx(26 * np.hypot(200, 150) / np.hypot(36, 24))
    assert got.K[0, 0] == got.K[1, 1] and tuple(got.K[:2, 2]) == (99.5, 74.5)


def test_intrinsics_from_exif_focal_plane_resolution(tmp_path):
    path = tmp_path / "p.jpg"
    exif = Image.Exif()
    ifd = exif.get_ifd(_EXIF_IFD)
    ifd[_FOCAL_MM], ifd[_FOCAL_PLANE_X_RES], ifd[_FOCAL_PLANE_UNIT] = 4.0, 1000.0, 4  # 1000 px per mm
    Image.new("RGB", (400, 300)).save(path, exif=exif.tobytes())
    got = photo_intrinsics(path, 400, 300, default_fov_degrees=54.0)
    assert got.source == "exif_focal_plane" and got.K[0, 0] == pytest.approx(4000.0)


def test_intrinsics_default_to_the_stated_field_of_view(tmp_path):
    path = tmp_path / "p.png"
    Image.new("RGB", (300, 400)).save(path)
    got = photo_intrinsics(path, 300, 400, default_fov_degrees=54.0)
    assert got.source == "default_fov"
    assert 2 * np.degrees(np.arctan(400 / 2 / got.K[1, 1])) == pytest.approx(54.0)
