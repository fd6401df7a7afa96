"""One photo through `g4splat run`: the tiny SEVA generates the views around it, the pipeline
reaches a mesh; without a diffusion backend the run is refused before anything is generated."""

from __future__ import annotations

import json

import numpy as np
import pytest
from g4splat_shared.scene_io import load_scene
from PIL import Image

from g4splat.cli import main
from g4splat.ingest.stage import INGESTED_SCENE_DIR
from g4splat.job.manifest import Manifest

pytestmark = pytest.mark.slow


def _room_photo(width: int, height: int) -> np.ndarray:
    """[H, W, 3] uint8: a floor, two walls and some texture, so the points have colours."""
    rng = np.random.default_rng(3)
    v, u = np.mgrid[0:height, 0:width]
    image = np.where((v > height * 0.6)[..., None], [120, 90, 60], np.where((u < width // 2)[..., None], [200, 190, 170], [170, 180, 200]))
    return np.clip(image + rng.normal(0, 12, image.shape), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    path = tmp_path_factory.mktemp("photo") / "room.png"
    Image.fromarray(_room_photo(160, 120)).save(path)
    return path


@pytest.fixture(scope="module")
def single_run(photo, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("single")
    weights = tmp / "weights"
    assert main(["weights", "tiny", "--backend", "seva", "--out", str(weights)]) == 0
    out = tmp / "out"
    argv = ["run", "--input", str(photo), "--out", str(out), "--method", "g4splat", "--preset", "test",
            "--inpainter", "seva", "--weights-dir", str(weights), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    return out


def test_a_single_photo_reaches_a_mesh(single_run):
    manifest = Manifest.load(single_run)
    assert all(s.status.value == "done" for s in manifest.stages)
    ingest = next(s for s in manifest.stages if s.name == "ingest").summary
    assert ingest["input"] == "single_photo" and ingest["images"] == 7
    assert ingest["single_view"]["backend"] == "seva" and ingest["single_view"]["intrinsics"] == "default_fov"
    assert (single_run / "mesh.ply").stat().st_size > 0
    assert any("single photo" in note for note in manifest.notes)


def test_the_generated_views_are_a_posed_scene_around_the_photo(single_run, photo):
    scene = load_scene(single_run / INGESTED_SCENE_DIR)
    assert scene.image_names[0] == "room.png" and len(scene.image_names) == 7
    cameras = scene.cameras
    np.testing.assert_allclose(cameras["room.png"].world_to_camera, np.eye(4), atol=1e-9)
    generated = [cameras[n] for n in scene.image_names[1:]]
    centre = np.array([0.0, 0.0, 2.0])
    for camera in generated:
        in_view = camera.world_to_camera[:3, :3] @ centre + camera.world_to_camera[:3, 3]
        np.testing.assert_allclose(in_view, [0, 0, 2.0], atol=1e-4)
        assert (camera.width, camera.height) == (160, 120)
    assert scene.train_names() == scene.image_names and scene.test_names() == []
    assert scene.points is not None and len(scene.points) >= 1000
    np.testing.assert_allclose(scene.points.xyz[:, 2], 2.0, atol=1e-6)
    metadata = json.loads((single_run / INGESTED_SCENE_DIR / "scene.json").read_text())
    assert metadata["up"] == [0.0, -1.0, 0.0] and metadata["single_view"]["backend"] == "seva"
    stored = np.asarray(Image.open(single_run / INGESTED_SCENE_DIR / "images" / "room.png"))
    np.testing.assert_array_equal(stored, np.asarray(Image.open(photo)))


def test_without_a_diffusion_backend_the_run_is_refused(photo, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", "--input", str(photo), "--out", str(out), "--preset", "test", "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "a single photo needs a diffusion inpainter" in err and "--inpainter seva or see3d" in err
    assert not (out / INGESTED_SCENE_DIR).exists()


def test_without_weights_the_run_says_which_folder_is_missing(photo, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", "--input", str(photo), "--out", str(out), "--preset", "test", "--inpainter", "seva",
                 "--weights-dir", str(tmp_path / "nothing"), "--quiet"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "generating the views around the photo with seva failed" in err and str(tmp_path / "nothing" / "seva") in err
