"""`g4splat run` on photos without poses: a procedural room's images alone go through ingest,
SfM, training and meshing (`--preset test`); the SfM cameras are checked against the room's
true cameras."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from g4splat_shared.scene_io import load_scene

from g4splat.cli import main
from g4splat.poses.alignment import RotationFrom, pose_errors
from g4splat.poses.posed_scene import POSED_SCENE_DIR
from g4splat.poses.up_and_scale import SceneFrame

pytestmark = pytest.mark.slow


def test_run_on_unposed_room_photos_makes_a_mesh(tmp_path, capsys):
    room = tmp_path / "room"
    # The bedroom: the living room's default path opens with a low-parallax sweep over brick and
    # diamond patterns on which SfM bends by up to 13 degrees (any resolution tried).
    synth = [
        "scene",
        "synth",
        "--out",
        str(room),
        "--kind",
        "bedroom",
        "--views",
        "24",
        "--width",
        "320",
        "--height",
        "240",
    ]
    assert main(synth) == 0
    photos = tmp_path / "photos"
    shutil.copytree(room / "images", photos)
    out = tmp_path / "out"
    assert main(["run", "--input", str(photos), "--out", str(out), "--preset", "test", "--method", "2dgs",
                 "--views", "8", "--quiet"]) == 0  # fmt: skip
    assert (out / "mesh.ply").stat().st_size > 0

    manifest = json.loads((out / "manifest.json").read_text())
    stages = {s["name"]: s for s in manifest["stages"]}
    assert [s["name"] for s in manifest["stages"]][:2] == ["ingest", "poses"]
    sfm = stages["poses"]["summary"]["sfm"]
    assert sfm["registered"] >= 22 and stages["poses"]["summary"]["pose_source"] == "sfm"
    assert len(stages["poses"]["summary"]["train_views"]) == 8 and stages["poses"]["summary"]["test_views"] == 0

    truth, posed = load_scene(room), load_scene(out / POSED_SCENE_DIR)
    names = sorted(posed.cameras)
    # Orientations fix the alignment's rotation: the centres lie near a plane (constant height).
    errors = pose_errors(
        np.stack([posed.cameras[n].world_to_camera for n in names]),
        np.stack([truth.cameras[n].world_to_camera for n in names]),
        RotationFrom.ORIENTATIONS,
    )
    centers = np.stack([truth.cameras[n].center for n in names])
    size = np.linalg.norm(centers[:, None] - centers[None], axis=-1).max()
    print(f"synth room: {sfm['registered']}/24 registered, centre error max {errors.center.max():.3f} m of "
          f"{size:.2f} m, rotation error max {errors.rotation_degrees.max():.2f} deg")  # fmt: skip
    assert errors.center.max() < 0.03 * size and errors.rotation_degrees.max() < 2.0

    frame = SceneFrame.load(out)
    up_in_room = errors.alignment.R @ frame.up
    assert np.degrees(np.arccos(up_in_room @ [0.0, 0.0, 1.0])) < 3.0, "the floor gives the room's up"
    metres_per_unit = errors.alignment.scale
    assert 0.4 < frame.units_per_metre * metres_per_unit < 2.5, "the scale guess is within a factor of 2.5"
