"""`g4splat eval` end to end on a scene folder and an output folder built by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import open3d as o3d
import pytest
import torch
from PIL import Image

from g4splat.cli import main
from g4splat.eval.lpips_vgg import LpipsVGG

WIDTH, HEIGHT = 40, 30
TEST_VIEWS = ("b.png", "c.png")


def write_plane(path, z: float = 0.0, cells: int = 50) -> None:
    ticks = np.linspace(-0.5, 0.5, cells + 1)
    xs, ys = np.meshgrid(ticks, ticks, indexing="ij")
    vertices = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)], axis=1)
    idx = np.arange((cells + 1) ** 2).reshape(cells + 1, cells + 1)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
        idx[:-1, 1:].ravel(),
    )
    triangles = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles)
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    assert o3d.io.write_triangle_mesh(str(path), mesh)


def photo(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH] / 8.0
    image = np.stack([0.5 + 0.3 * np.sin(x * rng.uniform(0.5, 2) + y) for _ in range(3)], -1)
    return (255 * image).round().astype(np.uint8)


@pytest.fixture
def scene(tmp_path):
    root = tmp_path / "scene"
    (root / "images").mkdir(parents=True)
    for seed, name in enumerate(("a.png", *TEST_VIEWS)):
        Image.fromarray(photo(seed)).save(root / "images" / name)
    (root / "split.json").write_text(json.dumps({"train": ["a.png"], "test": list(TEST_VIEWS)}))
    write_plane(root / "gt" / "mesh.ply")
    (root / "gt" / "depth").mkdir(parents=True)
    for seed, name in enumerate(TEST_VIEWS):
        depth = np.random.default_rng(seed).uniform(1.0, 4.0, (HEIGHT, WIDTH)).astype(np.float32)
        depth[:3] = 0.0  # unknown
        np.save(root / "gt" / "depth" / name.replace(".png", ".npy"), depth)
    return root


def noisy(image: np.ndarray, seed: int, sigma: float = 8.0) -> np.ndarray:
    noise = np.random.default_rng(100 + seed).normal(0, sigma, image.shape)
    return np.clip(image + noise, 0, 255).round().astype(np.uint8)


@pytest.fixture
def full_out(tmp_path, scene):
    out = tmp_path / "out"
    write_plane(out / "mesh.ply", z=0.01)
    (out / "renders" / "test").mkdir(parents=True)
    (out / "depth" / "test").mkdir(parents=True)
    for seed, name in enumerate(TEST_VIEWS, start=1):
        stem = name.removesuffix(".png")
        gt = np.asarray(Image.open(scene / "images" / name).convert("RGB"))
        Image.fromarray(noisy(gt, seed)).save(out / "renders" / "test" / f"{stem}.png")
        np.save(
            out / "depth" / "test" / f"{stem}.npy",
            1.1 * np.load(scene / "gt" / "depth" / f"{stem}.npy"),
        )
    return out


def run_eval(out, scene, *extra) -> dict:
    assert (
        main(["eval", "--pred", str(out), "--scene", str(scene), "--preset", "test", *extra]) == 0
    )
    return json.loads((out / "metrics.json").read_text())


def test_full_output_gets_every_metric(full_out, scene, monkeypatch, capsys):
    monkeypatch.delenv("G4SPLAT_WEIGHTS_DIR", raising=False)
    doc = run_eval(full_out, scene, "--seed", "7")

    assert doc["seed"] == 7
    assert doc["thresholds"] == {"fscore_cm": 5.0, "downsample_voxel_cm": 2.0}
    assert doc["protocol"] == "both"
    for protocol in ("reference", "samples"):
        mesh = doc["mesh"][protocol]
        assert mesh["chamfer_cm"] == pytest.approx(1.0, abs=0.05)
        assert mesh["fscore_pct"] == pytest.approx(100.0)
        assert mesh["normal_consistency"] == pytest.approx(1.0)
    assert doc["mesh"]["samples"]["samples_per_mesh"] == doc["sample_counts"]["samples"]

    rendering = doc["rendering"]
    assert set(rendering["views"]) == {"b", "c"}
    for stem in ("b", "c"):
        pred = (
            np.asarray(Image.open(full_out / "renders/test" / f"{stem}.png"), dtype=np.float64)
            / 255
        )
        gt = np.asarray(Image.open(scene / "images" / f"{stem}.png"), dtype=np.float64) / 255
        expected = -10 * math.log10(((pred - gt) ** 2).mean())
        assert rendering["views"][stem]["psnr_db"] == pytest.approx(expected)
        assert 0.0 < rendering["views"][stem]["ssim"] < 1.0
        assert rendering["views"][stem]["lpips_vgg"] is None
    assert rendering["mean"]["psnr_db"] == pytest.approx(
        np.mean([rendering["views"][s]["psnr_db"] for s in ("b", "c")])
    )
    assert "LPIPS weights not found" in doc["absent"]["rendering.lpips_vgg"]

    depth = doc["depth"]
    assert depth["num_views"] == 2
    assert depth["mean"]["abs_rel"] == pytest.approx(0.1, abs=1e-5)
    assert depth["mean"]["delta_1_25_pct"] == pytest.approx(100.0)
    assert depth["mean"]["valid_fraction"] == pytest.approx((HEIGHT - 3) / HEIGHT)
    assert set(doc["absent"]) == {"rendering.lpips_vgg"}

    printed = capsys.readouterr().out
    assert "Chamfer (cm)" in printed and "PSNR (dB)" in printed


def test_lpips_is_reported_when_weights_are_found(full_out, scene, tmp_path):
    folder = tmp_path / "weights" / "lpips_vgg"
    folder.mkdir(parents=True)
    torch.manual_seed(0)
    model = LpipsVGG()
    torch.save(model.features.state_dict(), folder / "vgg16_features.pth")
    torch.save(
        {f"lin{k}.model.1.weight": lin.weight.abs() for k, lin in enumerate(model.lin)},
        folder / "vgg.pth",
    )
    doc = run_eval(
        full_out, scene, "--weights-dir", str(tmp_path / "weights"), "--protocol", "reference"
    )
    values = [doc["rendering"]["views"][s]["lpips_vgg"] for s in ("b", "c")]
    assert all(math.isfinite(v) and v > 0 for v in values)
    assert doc["rendering"]["mean"]["lpips_vgg"] == pytest.approx(np.mean(values))
    assert "rendering.lpips_vgg" not in doc["absent"]
    assert doc["mesh"]["samples"] is None
    assert "not requested" in doc["absent"]["mesh.samples"]


def test_mesh_only_output_reports_rendering_and_depth_absent(tmp_path, scene):
    out = tmp_path / "mesh_only"
    write_plane(out / "mesh.ply", z=0.03)
    doc = run_eval(out, scene, "--protocol", "samples", "--samples", "5000")
    assert doc["mesh"]["samples"]["chamfer_cm"] == pytest.approx(3.0, abs=0.05)
    assert doc["mesh"]["samples"]["samples_per_mesh"] == 5000
    assert doc["rendering"] is None and doc["depth"] is None
    assert "no test-view renders" in doc["absent"]["rendering"]
    assert "no test-view depths" in doc["absent"]["depth"]


def test_output_without_mesh_reports_mesh_absent(tmp_path, scene):
    out = tmp_path / "empty"
    out.mkdir()
    doc = run_eval(out, scene)
    assert doc["mesh"] == {"reference": None, "samples": None}
    assert "no predicted mesh" in doc["absent"]["mesh.reference"]
    assert "no predicted mesh" in doc["absent"]["mesh.samples"]


def test_missing_pred_folder_is_a_user_error(tmp_path, scene, capsys):
    assert main(["eval", "--pred", str(tmp_path / "nope"), "--scene", str(scene)]) == 2
    assert "is not a folder" in capsys.readouterr().err
