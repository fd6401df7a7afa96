"""`g4splat run --method pm --preset test` on a tiny procedural room: planes.json, plane-aware
depth that training reads, and a mesh."""

from __future__ import annotations

import json

import numpy as np
import pytest
from g4splat_shared.enums import StageStatus

from g4splat.cli import main
from g4splat.job.manifest import Manifest
from g4splat.planes.files import load_plane_depths
from g4splat.planes.plane_depth import DepthSource

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def tiny_room(tmp_path_factory):
    root = tmp_path_factory.mktemp("room") / "living"
    assert main(["scene", "synth", "--out", str(root), "--seed", "1", "--kind", "living",
                 "--views", "20", "--width", "160", "--height", "120"]) == 0  # fmt: skip
    return root


@pytest.fixture(scope="module")
def pm_run(tiny_room, tmp_path_factory):
    out = tmp_path_factory.mktemp("pm")
    assert main(["run", "--input", str(tiny_room), "--out", str(out), "--method", "pm", "--preset", "test", "--quiet"]) == 0
    return out


def test_pm_runs_the_matcha_stages_with_planes_before_training(pm_run):
    manifest = Manifest.load(pm_run)
    names = [s.name for s in manifest.stages]
    assert names.index("charts") < names.index("planes") < names.index("train")
    assert all(s.status is StageStatus.DONE for s in manifest.stages)
    assert manifest.method.value == "pm"
    summary = next(s.summary for s in manifest.stages if s.name == "planes")
    assert summary["fitted_planes"] >= 1 and summary["unit_scale"] == 1.0, "the procedural room is metric"


def test_pm_writes_planes_json_and_a_mesh(pm_run, tiny_room):
    doc = json.loads((pm_run / "planes.json").read_text())
    fitted = [p for p in doc["planes"] if p["fitted"]]
    assert fitted
    split = json.loads((tiny_room / "split.json").read_text())
    for plane in fitted:
        assert abs(np.linalg.norm(plane["normal"]) - 1) < 1e-5 and plane["inliers"] > 0
        assert set(plane["views"]) <= set(split["train"])
    assert (pm_run / "mesh.ply").stat().st_size > 0
    assert (pm_run / "work" / "planes" / "planes_points.ply").stat().st_size > 0
    assert len(list((pm_run / "work" / "planes").glob("*.overlay.png"))) == len(split["train"])


def test_plane_aware_depth_is_published_for_training(pm_run):
    depths = load_plane_depths(pm_run)
    assert len(depths) == 5
    some_plane = False
    for view in depths.values():
        assert view.depth.shape == view.labels.shape == view.source.shape and view.labels.dtype == np.int16
        assert not np.any(view.depth == 0), "invalid depth is NaN, never 0"
        assert np.all(np.isnan(view.depth) == (view.source == DepthSource.INVALID))
        on_plane = view.source == DepthSource.PLANE
        assert np.all(view.labels[on_plane] >= 0)
        assert np.all(view.curvature[on_plane] == 0)
        some_plane |= bool(on_plane.any())
    assert some_plane


def test_the_room_heights_are_published_and_the_mesh_stage_reads_them(pm_run, tiny_room):
    from g4splat.planes.room_file import load_room

    room = load_room(pm_run)
    assert room is not None and room.unit_scale == 1.0
    np.testing.assert_allclose(room.up, [0.0, 0.0, 1.0], atol=0.05)
    manifest = Manifest.load(pm_run)
    planes = next(s.summary for s in manifest.stages if s.name == "planes")
    assert planes["room"] == {"floor": room.floor, "ceiling": room.ceiling, "floor_from": room.floor_from}
    mesh = next(s.summary for s in manifest.stages if s.name == "mesh")
    if room.floor_measured:
        crop = mesh["floor_crop"]
        assert crop["floor"] == room.floor and crop["height"] < room.floor
        assert 0.0 <= crop["removed_area_pct"] < 100.0
    else:
        assert mesh["floor_crop"] is None, "an assumed floor crops nothing"
