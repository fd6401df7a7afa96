from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from g4splat_shared.camera import Camera, look_at
from g4splat_shared.scene_io.images import read_rgb
from g4splat_shared.scene_io.kapture import (
    read_depth_png_mm,
    read_pose_txt,
    read_seven_scenes,
)
from PIL import Image


def stairs(shared_data: Path) -> Path:
    return shared_data / "7scenes_stairs_kapture" / "microsoft" / "stairs"


def depth_consistency(depth0: np.ndarray, cam0: Camera, depth1: np.ndarray,
                      cam1: Camera, occlusion_margin: float = 0.1) -> tuple[float, float]:
    """Lift frame 0's depth to 3D, project it into frame 1 and compare with frame 1's depth.

    A point more than `occlusion_margin` metres behind frame 1's surface is hidden there
    (z-buffer test) and left out. Returns (median |z - depth1| in metres over the visible
    points, fraction of the points with valid depth in both frames that are visible).
    """
    points = cam0.unproject_depth(depth0)[depth0 > 0]
    uv, z = cam1.project(points)
    u, v = np.round(uv[:, 0]), np.round(uv[:, 1])
    inside = (z > 0) & (u >= 0) & (u < cam1.width) & (v >= 0) & (v < cam1.height)
    observed = depth1[v[inside].astype(int), u[inside].astype(int)]
    both = observed > 0
    behind = z[inside][both] - observed[both]
    visible = behind < occlusion_margin
    return float(np.median(np.abs(behind[visible]))), float(visible.mean())


def test_depth_png_in_millimetres(tmp_path: Path) -> None:
    raw = np.array([[0, 1500], [65535, 2722]], dtype=np.uint16)
    Image.fromarray(raw).save(tmp_path / "d.png")
    depth = read_depth_png_mm(tmp_path / "d.png")
    assert depth.dtype == np.float32
    np.testing.assert_allclose(depth, [[0.0, 1.5], [0.0, 2.722]], rtol=1e-6)


def test_pose_file_is_camera_to_world(tmp_path: Path) -> None:
    w2c = look_at(np.array([1.0, 2.0, 0.5]), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    c2w = np.linalg.inv(w2c)
    np.savetxt(tmp_path / "frame-000000.pose.txt", np.round(c2w, 7))
    read = read_pose_txt(tmp_path / "frame-000000.pose.txt")
    np.testing.assert_allclose(read, c2w, atol=1e-6)
    np.testing.assert_allclose(read[:3, :3].T @ read[:3, :3], np.eye(3), atol=1e-14)
    np.savetxt(tmp_path / "bad.pose.txt", np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="orthonormal"):
        read_pose_txt(tmp_path / "bad.pose.txt")


def test_not_a_seven_scenes_folder(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no seq-NN folders"):
        read_seven_scenes(tmp_path)


def test_stairs_frames(shared_data: Path) -> None:
    frames = read_seven_scenes(stairs(shared_data))

    assert len(frames) == 12
    assert frames[0].name == "seq-01/frame-000000" and frames[-1].name == "seq-04/frame-000002"
    for frame in frames:
        assert (frame.camera.fx, frame.camera.cx, frame.camera.cy) == (585.0, 320.0, 240.0)
        depth = read_depth_png_mm(frame.depth_path)
        assert depth.shape == (480, 640)
        valid = depth[depth > 0]
        assert valid.size > 0.5 * depth.size and 0.3 < np.median(valid) < 4.0
        assert read_rgb(frame.color_path).shape == (480, 640, 3)


def test_stairs_depth_reprojects_onto_the_next_frame(shared_data: Path) -> None:
    frames = read_seven_scenes(stairs(shared_data))
    depths = {f.name: read_depth_png_mm(f.depth_path) for f in frames}
    pairs = [(a, b) for a, b in zip(frames, frames[1:]) if a.name[:6] == b.name[:6]]
    assert len(pairs) == 8

    for a, b in pairs:
        median, visible = depth_consistency(depths[a.name], a.camera, depths[b.name], b.camera)
        assert median < 0.02, f"{a.name} -> {b.name}: median depth error {median:.3f} m"
        assert visible > 0.95, f"{a.name} -> {b.name}: only {visible:.1%} consistent"

    # The check is sensitive: moving the target camera 10 cm along its view breaks it.
    a, b = pairs[0]
    shifted = b.camera.world_to_camera.copy()
    shifted[2, 3] -= 0.1
    median, _ = depth_consistency(depths[a.name], a.camera, depths[b.name],
                                  b.camera.with_pose(shifted))
    assert median > 0.05
