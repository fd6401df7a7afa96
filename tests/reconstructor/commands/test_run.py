"""`g4splat run` end to end on a tiny generated scene, its resume, and its one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from g4splat_shared.enums import StageStatus
from g4splat_shared.scene_io.ply import read_vertex_ply
from PIL import Image

from fixtures import box_room
from g4splat.cli import main
from g4splat.export.splats import attribute_names, read_splats_ply
from g4splat.job.manifest import Manifest

STAGES = ["ingest", "poses", "points", "train", "render_test", "mesh", "export", "eval"]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return box_room.write_scene(tmp_path_factory.mktemp("scene"), count=20, width=160, height=120, train=5)


@pytest.fixture(scope="module")
def finished_run(scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    assert main(["run", "--input", str(scene), "--out", str(out), "--method", "2dgs", "--preset", "test", "--quiet"]) == 0
    return out


def test_run_writes_every_output(scene, finished_run):
    out = finished_run
    manifest = Manifest.load(out)
    assert [s.name for s in manifest.stages] == STAGES
    assert all(s.status is StageStatus.DONE and s.seconds is not None for s in manifest.stages)
    assert manifest.method.value == "2dgs" and manifest.preset.value == "test" and manifest.seed == 0
    assert manifest.config["mesh"]["resolution"] == 128, "the resolved config is recorded"
    summary = {s.name: s.summary for s in manifest.stages}
    assert summary["points"]["source"] == "triangulated" and summary["points"]["points"] >= 20

    for name in ("mesh.ply", "mesh.glb", "mesh.obj"):
        assert (out / name).stat().st_size > 0
    mesh = read_mesh_vertices(out / "mesh.ply")
    assert len(mesh) == summary["mesh"]["vertices"] > 0
    # Even after tens of iterations the surfels sit near the walls, and so does the fused surface;
    # without the distortion loss (the released code's weights) a tenth of it may still float.
    margin = 5 * summary["mesh"]["voxel_size"]
    inside = np.all((mesh > box_room.LO - margin) & (mesh < box_room.HI + margin), axis=1)
    assert inside.mean() > 0.85
    assert np.median(box_room.distance_to_surface(mesh)) < 0.1

    surfels = summary["train"]["surfels"]
    assert list(read_vertex_ply(out / "splats.ply")) == attribute_names(2)
    assert list(read_vertex_ply(out / "splats_3dgs.ply")) == attribute_names(3)
    assert read_splats_ply(out / "splats.ply").count == surfels == read_splats_ply(out / "splats_3dgs.ply").count

    assert sorted(p.name for p in (out / "cameras").iterdir()) == [
        "cameras.txt", "images.txt", "points3D.txt", "transforms.json",
    ]  # fmt: skip
    frames = json.loads((out / "cameras" / "transforms.json").read_text())["frames"]
    split = json.loads((scene / "split.json").read_text())
    assert [f["file_path"] for f in frames] == [f"images/{n}" for n in split["train"]]

    stems = sorted(n.removesuffix(".png") for n in split["test"])
    assert sorted(p.stem for p in (out / "renders" / "test").glob("*.png")) == stems
    assert sorted(p.stem for p in (out / "depth" / "test").glob("*.npy")) == stems
    depth = np.load(out / "depth" / "test" / f"{stems[0]}.npy")
    assert depth.shape == (120, 160) and depth.dtype == np.float32
    assert Image.open(out / "renders" / "test" / f"{stems[0]}.png").size == (160, 120)
    preview = np.asarray(Image.open(out / "renders" / "mesh_preview.png"))
    assert preview.shape[1] == 160 and preview.std() > 0

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["rendering"]["num_views"] == len(stems)
    assert metrics["mesh"]["samples"]["fscore_pct"] is not None


def read_mesh_vertices(path):
    import open3d as o3d

    return np.asarray(o3d.io.read_triangle_mesh(str(path)).vertices)


def test_rerun_skips_every_stage(scene, finished_run, capsys):
    out = finished_run
    stamps = {p: p.stat().st_mtime_ns for p in [out / "mesh.ply", out / "splats.ply", out / "work" / "train" / "surfels.pt"]}
    capsys.readouterr()
    assert main(["run", "--input", str(scene), "--out", str(out), "--method", "2dgs", "--preset", "test"]) == 0
    err = capsys.readouterr().err
    assert err.count("done earlier, skipped") == len(STAGES)
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())
    assert all(s.status is StageStatus.DONE for s in Manifest.load(out).stages)


def run_and_capture(capsys, *args: str) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["run", *args, "--preset", "test", "--quiet"])
    return code, capsys.readouterr().err


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("g4splat: error: "), err
    for fragment in fragments:
        assert fragment in lines[0]


def test_bad_inputs_exit_with_one_line(scene, tmp_path, capsys):
    code, err = run_and_capture(capsys, "--input", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o1"))
    assert_one_line_error(code, err, "input not found")

    empty = tmp_path / "empty"
    (empty / "images").mkdir(parents=True)
    code, err = run_and_capture(capsys, "--input", str(empty), "--out", str(tmp_path / "o2"))
    assert_one_line_error(code, err)

    code, err = run_and_capture(capsys, "--input", str(scene), "--out", str(tmp_path / "o3"), "--method", "nerf")
    assert_one_line_error(code, err, "unknown method", "2dgs")

    code, err = run_and_capture(
        capsys, "--input", str(scene), "--out", str(tmp_path / "o5"), "--set", "poses.min_points=1000000"
    )
    assert_one_line_error(code, err, "too few initial points")

    code, err = run_and_capture(capsys, "--input", str(scene), "--out", str(tmp_path / "o6"), "--set", "mesh.nope=1")
    assert_one_line_error(code, err, "invalid configuration")
    code, err = run_and_capture(capsys, "--input", str(scene), "--out", str(tmp_path / "o7"), "--set", "novalue")
    assert_one_line_error(code, err, "SECTION.FIELD=VALUE")
    code, err = run_and_capture(capsys, "--input", str(scene), "--out", str(tmp_path / "o8"), "--views", "0")
    assert_one_line_error(code, err, "--views")


def test_an_output_folder_of_another_run_is_refused(scene, finished_run, capsys):
    code, err = run_and_capture(capsys, "--input", str(scene), "--out", str(finished_run), "--seed", "5")
    assert_one_line_error(code, err, "seed=0", "another --out")
