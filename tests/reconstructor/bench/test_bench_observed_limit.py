"""The observed-limit row: the training views' true depth, fused and evaluated like a method."""

from __future__ import annotations

import json

import pytest
from g4splat_shared.enums import Preset

from fixtures import box_room
from g4splat.bench._observed_limit import observed_limit_run
from g4splat.methods.reconstruct import job_config


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return box_room.write_scene(tmp_path_factory.mktemp("box"), count=8, width=128, height=96, train=4)


def test_fused_true_depth_is_close_to_the_room_and_sees_part_of_it(scene, tmp_path):
    config = job_config(Preset.TEST, overrides={"eval": {"samples": 20_000}})
    doc = observed_limit_run(scene, tmp_path / "observed", config, seed=0)
    mesh = doc["mesh"]["samples"]
    assert (tmp_path / "observed" / "mesh.ply").is_file()
    assert json.loads((tmp_path / "observed" / "metrics.json").read_text())["mesh"]["samples"] == mesh
    # Accurate where it sees (only the fusion's voxels off) ...
    assert mesh["accuracy_cm"] < 5.0
    # ... and four views of a box leave some of it unseen, which the limit must show.
    assert mesh["completeness_cm"] > mesh["accuracy_cm"]
    assert mesh["precision_pct"] > 70.0 and 5.0 < mesh["recall_pct"] < mesh["precision_pct"]


def test_a_scene_without_true_depth_is_refused(scene, tmp_path):
    import shutil

    from g4splat.core.errors import UserError

    copy = tmp_path / "copy"
    shutil.copytree(scene, copy)
    shutil.rmtree(copy / "gt" / "depth")
    with pytest.raises(UserError):
        observed_limit_run(copy, tmp_path / "out", job_config(Preset.TEST), seed=0)
