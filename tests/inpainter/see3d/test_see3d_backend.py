"""See3D end to end on tiny random weights in the published layout."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import CameraSpec, InpaintImages, InpaintParameters, InpaintRequest, TargetView
from safetensors.torch import load_file, save_file

from g4splat_inpainter.backends import BackendUnavailable, load_backend
from g4splat_inpainter.backends.see3d.backend import Backend
from g4splat_inpainter.backends.see3d.config import See3DSettings, See3DUNet
from g4splat_inpainter.runtime import RuntimeOptions
from g4splat_inpainter.weights import check_weights, write_tiny_weights

pytestmark = pytest.mark.slow
UNET_FILE = "unet/sparse/ema-checkpoint/diffusion_pytorch_model.safetensors"


@pytest.fixture(scope="module")
def weights_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    write_tiny_weights(InpainterBackend.SEE3D, root / "see3d", seed=0)
    return root


def _request(n_targets, steps=2, seed=3, width=40, height=30):
    camera = Camera(K=intrinsics_from_fov(width, height, 60.0), width=width, height=height, world_to_camera=np.eye(4))
    spec = CameraSpec.from_camera(camera)
    return InpaintRequest(
        request_id="rq", job_id="job", backend=InpainterBackend.SEE3D, seed=seed,
        targets=[TargetView(image=f"t/{i}.png", mask=f"m/{i}.png", camera=spec) for i in range(n_targets)],
        parameters=InpaintParameters(num_inference_steps=steps),
    )  # fmt: skip


def _images(n_targets, width=40, height=30):
    rng = np.random.default_rng(0)
    seen = np.zeros((height, width), dtype=bool)
    seen[:, : width // 2] = True
    return InpaintImages(
        references=(rng.integers(0, 256, (height, width + 20, 3), dtype=np.uint8),),
        targets=tuple(rng.integers(0, 256, (height, width, 3), dtype=np.uint8) for _ in range(n_targets)),
        seen=(seen,) * n_targets,
    )


def test_tiny_weights_pass_the_check(weights_dir):
    assert check_weights(InpainterBackend.SEE3D, weights_dir / "see3d") == []


def test_a_renamed_tensor_is_named_by_the_check_and_refused_by_the_loader(weights_dir, tmp_path):
    broken = tmp_path / "see3d"
    shutil.copytree(weights_dir / "see3d", broken)
    state = load_file(broken / UNET_FILE)
    state["middle_block.1.proj_in.weight_renamed"] = state.pop("middle_block.1.proj_in.weight")
    save_file(state, broken / UNET_FILE)
    problems = check_weights(InpainterBackend.SEE3D, broken)
    assert any("missing tensor middle_block.1.proj_in.weight" in p and UNET_FILE in p for p in problems)
    assert any("unexpected tensor middle_block.1.proj_in.weight_renamed" in p for p in problems)
    with pytest.raises(BackendUnavailable, match=r"middle_block\.1\.proj_in\.weight"):
        load_backend(InpainterBackend.SEE3D, tmp_path)


def test_a_missing_part_is_named(weights_dir, tmp_path):
    broken = tmp_path / "see3d"
    shutil.copytree(weights_dir / "see3d", broken)
    (broken / "vae" / "diffusion_pytorch_model.safetensors").unlink()
    shutil.rmtree(broken / "tokenizer")
    problems = check_weights(InpainterBackend.SEE3D, broken)
    assert any(str(broken / "vae") in p and "missing weights file" in p for p in problems)
    assert any(str(broken / "tokenizer" / "vocab.json") in p for p in problems)


def test_the_backend_completes_every_target_keeping_seen_pixels(weights_dir):
    backend = load_backend(InpainterBackend.SEE3D, weights_dir)
    images = _images(3)
    out = backend.inpaint(_request(3), images)
    assert len(out) == 3
    for image, render, seen in zip(out, images.targets, images.seen):
        assert image.shape == render.shape and image.dtype == np.uint8
        np.testing.assert_array_equal(image[seen], render[seen])
        assert not np.array_equal(image[~seen], render[~seen])
    again = backend.inpaint(_request(3), images)
    np.testing.assert_array_equal(again[0], out[0])  # seeded
    other = backend.inpaint(_request(3, seed=4), images)
    assert not np.array_equal(other[0], out[0])


def test_the_single_unet_is_selectable(weights_dir, monkeypatch):
    monkeypatch.setenv("G4SPLAT_SEE3D_UNET", "single")
    backend = load_backend(InpainterBackend.SEE3D, weights_dir)
    assert backend.settings.unet is See3DUNet.SINGLE
    sparse = Backend(See3DSettings(unet=See3DUNet.SPARSE))
    sparse.load(weights_dir, RuntimeOptions())
    images = _images(1)
    assert not np.array_equal(backend.inpaint(_request(1), images)[0], sparse.inpaint(_request(1), images)[0])


def test_a_memory_budget_splits_the_request_and_still_completes_it(weights_dir):
    backend = Backend(See3DSettings(image_size=128))
    backend.load(weights_dir, RuntimeOptions(memory_budget_gb=4.6 + 1.2 * 3 * (128 / 512) ** 2 * 2))
    images = _images(4)
    out = backend.inpaint(_request(4, steps=1), images)
    assert [o.shape for o in out] == [t.shape for t in images.targets]


def test_from_random_builds_a_loaded_tiny_model():
    backend = Backend.from_random("tiny", RuntimeOptions(), seed=1)
    backend.settings = See3DSettings(image_size=128)
    out = backend.inpaint(_request(1, steps=1), _images(1))
    assert out[0].shape == (30, 40, 3)
