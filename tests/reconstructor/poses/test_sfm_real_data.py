"""SfM on real captures (`../shared/data`, see its README and PROVENANCE files), through the
ingest and poses stages. Slow: SIFT and mapping on two cores take tens of seconds per set."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from g4splat_shared.enums import Method, Preset
from g4splat_shared.scene_io import load_scene

from g4splat.config import resolve_config
from g4splat.ingest.stage import IngestStage
from g4splat.job.context import JobContext
from g4splat.poses.alignment import pose_errors
from g4splat.poses.posed_scene import posed_scene_dir
from g4splat.poses.stage import PosesStage
from g4splat.poses.up_and_scale import SceneFrame

pytestmark = pytest.mark.slow


def pose_with_sfm(input_path: Path, out_dir: Path, max_image_size: int) -> tuple[dict, dict, JobContext]:
    ctx = JobContext(
        scene_dir=input_path,
        out_dir=out_dir,
        config=resolve_config(Preset.CPU, {"ingest": {"max_image_size": max_image_size}}),
        method=Method.TWO_DGS,
        preset=Preset.CPU,
        seed=0,
    )
    ingest = IngestStage().run(ctx)
    return ingest, PosesStage().run(ctx), ctx


def read_strecha_camera(path: Path) -> np.ndarray:
    """World-to-camera [4, 4] of a Strecha `.camera` file (R camera-to-world, t the centre)."""
    values = [float(v) for v in path.read_text().split()]
    R_c2w, center = np.array(values[12:21]).reshape(3, 3), np.array(values[21:24])
    T = np.eye(4)
    T[:3, :3] = R_c2w.T
    T[:3, 3] = -R_c2w.T @ center
    return T


def test_tum_office_frames_register(shared_data, tmp_path):
    ingest, poses, ctx = pose_with_sfm(shared_data / "tum_fr3_superglue" / "rgb", tmp_path, 640)
    assert ingest["images"] == 17 and ingest["sizes"] == [[640, 480]]
    sfm = poses["sfm"]
    print("TUM fr3:", {k: sfm[k] for k in ("registered", "points", "mean_reprojection_error_px", "focal_px")})
    assert sfm["registered"] >= 15 and sfm["matching"] == "exhaustive"
    # Published TUM fr3 colour intrinsics: fx 535.4, fy 539.2 (PROVENANCE.md).
    assert all(500 < f < 575 for f in sfm["focal_px"])
    assert len(poses["train_views"]) == sfm["registered"] and poses["test_views"] == 0
    frame = SceneFrame.load(tmp_path)
    assert not frame.metric and frame.units_per_metre > 0


def test_strecha_fountain_poses_match_ground_truth(shared_data, tmp_path):
    root = shared_data / "strecha_fountain_P11"
    ingest, poses, ctx = pose_with_sfm(root / "images", tmp_path, 1024)
    assert ingest["sizes"] == [[1024, 683]] and poses["sfm"]["registered"] == 11
    scene = load_scene(posed_scene_dir(ctx))
    names = sorted(scene.cameras)
    estimated = np.stack([scene.cameras[n].world_to_camera for n in names])
    truth = np.stack([read_strecha_camera(root / "gt_dense_cameras" / f"{n}.camera") for n in names])
    errors = pose_errors(estimated, truth)
    centers = -np.einsum("nji,nj->ni", truth[:, :3, :3], truth[:, :3, 3])
    size = np.linalg.norm(centers[:, None] - centers[None], axis=-1).max()
    print(
        f"Strecha fountain-P11: centre error max {errors.center.max():.4f} m "
        f"({100 * errors.center.max() / size:.3f}% of {size:.2f} m), rotation error max "
        f"{errors.rotation_degrees.max():.3f} deg, mean {errors.rotation_degrees.mean():.3f} deg"
    )
    assert errors.center.max() < 0.01 * size
    assert errors.rotation_degrees.max() < 1.0
    # Ground-truth focal length 2759.5 px at 3072 px wide is 919.8 px at 1024.
    assert all(abs(c.fx - 919.8) < 0.02 * 919.8 for c in scene.cameras.values())


def test_apartment_video_frames_give_a_room_sized_cloud(shared_data, tmp_path):
    ingest, poses, ctx = pose_with_sfm(shared_data / "cut3r_indoor_video_frames" / "001", tmp_path, 640)
    assert ingest["sizes"] == [[640, 360]] and ingest["resized"] == 13
    sfm = poses["sfm"]
    scene = load_scene(posed_scene_dir(ctx))
    frame = SceneFrame.load(tmp_path)
    xyz = scene.points.xyz
    low, high = np.percentile(xyz, 5, axis=0), np.percentile(xyz, 95, axis=0)
    extent_m = np.linalg.norm(high - low) / frame.units_per_metre
    print(f"cut3r 001: {sfm['registered']}/13 registered, {len(xyz)} points, extent {extent_m:.1f} m (estimated scale)")
    assert sfm["registered"] >= 11 and len(xyz) > 500
    assert 2.0 < extent_m < 20.0
    heights = (xyz - xyz.mean(axis=0)) @ frame.up
    assert np.percentile(heights, 95) - np.percentile(heights, 5) < 0.8 * np.linalg.norm(high - low)
