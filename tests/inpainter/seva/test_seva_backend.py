"""The SEVA backend on tiny random weights in the published layout."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.inpaint_protocol import (
    CameraSpec,
    InpaintImages,
    InpaintParameters,
    InpaintRequest,
    ReferenceView,
    TargetView,
)
from safetensors.torch import load_file, save_file

from g4splat_inpainter.backends.base import BackendUnavailable
from g4splat_inpainter.backends.seva.backend import Backend
from g4splat_inpainter.backends.seva.generate import working_size
from g4splat_inpainter.backends.seva.weights import check_weights, write_tiny_weights
from g4splat_inpainter.runtime import RuntimeOptions


@pytest.fixture(scope="module")
def weights_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("weights")
    write_tiny_weights(root / "seva", seed=0)
    return root


@pytest.fixture(scope="module")
def backend(weights_dir) -> Backend:
    loaded = Backend()
    loaded.load(weights_dir, RuntimeOptions(device="cpu"))
    return loaded


def _camera(x: float, width: int = 80, height: int = 64) -> Camera:
    return Camera(
        K=intrinsics_from_fov(width, height, 60.0),
        width=width,
        height=height,
        world_to_camera=look_at(np.array([x, 0.0, -2.0]), np.zeros(3), np.array([0.0, -1.0, 0.0])),
    )


def _request(n_targets: int, seed: int = 0, n_refs: int = 1) -> tuple[InpaintRequest, InpaintImages]:
    refs = [ReferenceView(image=f"r/{i}.png", camera=CameraSpec.from_camera(_camera(-0.2 * i, 96, 72))) for i in range(n_refs)]
    targets = [
        TargetView(image=f"t/{i}.png", mask=f"m/{i}.png", camera=CameraSpec.from_camera(_camera(0.1 * (i + 1))))
        for i in range(n_targets)
    ]
    request = InpaintRequest(
        request_id="rq", job_id="job", backend="seva", seed=seed, references=refs, targets=targets,
        parameters=InpaintParameters(num_inference_steps=2),
    )  # fmt: skip
    rng = np.random.default_rng(1)
    images = InpaintImages(
        references=tuple(rng.integers(0, 256, (72, 96, 3), dtype=np.uint8) for _ in range(n_refs)),
        targets=tuple(np.zeros((64, 80, 3), np.uint8) for _ in range(n_targets)),
        seen=tuple(np.zeros((64, 80), bool) for _ in range(n_targets)),
    )
    return request, images


def test_tiny_weights_are_in_the_published_layout_and_pass_the_check(weights_dir):
    folder = weights_dir / "seva"
    for name in ("model.safetensors", "vae/config.json", "vae/diffusion_pytorch_model.safetensors",
                 "image_encoder/config.json", "image_encoder/model.safetensors"):  # fmt: skip
        assert (folder / name).is_file(), name
    assert check_weights(folder) == []


def test_check_names_a_renamed_tensor_and_a_wrong_shape(weights_dir, tmp_path):
    import shutil

    folder = tmp_path / "seva"
    shutil.copytree(weights_dir / "seva", folder)
    state = load_file(folder / "model.safetensors")
    state["out.2.weight_renamed"] = state.pop("out.2.weight")
    save_file(state, folder / "model.safetensors")
    vae = load_file(folder / "vae" / "diffusion_pytorch_model.safetensors")
    vae["decoder.conv_out.bias"] = vae["decoder.conv_out.bias"][:2].clone()
    save_file(vae, folder / "vae" / "diffusion_pytorch_model.safetensors")
    (folder / "image_encoder" / "model.safetensors").unlink()

    problems = check_weights(folder)
    text = "\n".join(problems)
    assert f"{folder / 'model.safetensors'}: missing tensor out.2.weight (expected [4, 32, 3, 3])" in problems
    assert f"{folder / 'model.safetensors'}: unexpected tensor out.2.weight_renamed [4, 32, 3, 3]" in problems
    assert "diffusion_pytorch_model.safetensors: tensor decoder.conv_out.bias has shape [2], expected [3]" in text
    assert f"{folder / 'image_encoder'}: missing weights file" in text
    assert len(problems) == 4
    with pytest.raises(BackendUnavailable, match="missing tensor out.2.weight"):
        Backend().load(tmp_path, RuntimeOptions())


def test_load_refuses_without_a_folder(tmp_path):
    with pytest.raises(BackendUnavailable, match="no weights folder is configured"):
        Backend().load(None, RuntimeOptions())
    assert check_weights(tmp_path / "seva") == [f"{tmp_path / 'seva'}: no such folder (it should hold model.safetensors, vae/ and image_encoder/)"]
    with pytest.raises(BackendUnavailable, match="which does not exist"):
        Backend().load(tmp_path, RuntimeOptions())


def test_inpaint_returns_a_seeded_image_per_target_that_depends_on_the_reference(backend):
    request, images = _request(3, seed=4)
    first = backend.inpaint(request, images)
    again = backend.inpaint(request, images)
    other_seed = backend.inpaint(request.model_copy(update={"seed": 5}), images)
    other_ref = backend.inpaint(request, dataclasses.replace(images, references=(255 - images.references[0],)))

    assert [im.shape for im in first] == [(64, 80, 3)] * 3 and all(im.dtype == np.uint8 for im in first)
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(a, b) for a, b in zip(first, other_seed))
    assert any(not np.array_equal(a, b) for a, b in zip(first, other_ref))


def test_a_request_longer_than_one_forward_runs_in_two_passes(backend):
    short = dataclasses.replace(backend.sampling, frames_per_forward=4, max_references=1)
    two_pass = Backend(short)
    two_pass._attach((backend._models.unet, backend._models.vae, backend._models.image_encoder), RuntimeOptions())
    request, images = _request(7, n_refs=2)
    out = two_pass.inpaint(request, images)

    assert [im.shape for im in out] == [(64, 80, 3)] * 7
    assert len({im.tobytes() for im in out}) == 7


def test_inpaint_needs_a_reference(backend):
    request, images = _request(1, n_refs=0)
    with pytest.raises(ValueError, match="at least one reference"):
        backend.inpaint(request, images)


def test_from_random_tiny_is_loaded_and_refuses_unknown_sizes():
    backend = Backend.from_random("tiny", RuntimeOptions(), seed=1)
    request, images = _request(1)
    assert backend.inpaint(request, images)[0].shape == (64, 80, 3)
    with pytest.raises(ValueError, match="size must be one of"):
        Backend.from_random("huge", RuntimeOptions())


def test_working_size_keeps_the_aspect_within_the_models_576():
    assert working_size(1024, 768, 576, 64) == (768, 576)
    assert working_size(80, 64, 576, 64) == (64, 64)
    assert working_size(480, 640, 576, 64) == (448, 576)
    assert working_size(32, 20, 576, 64) == (128, 64)


def test_normalised_intrinsics_follow_sevas_half_pixel_centres():
    """Our principal point (W-1)/2 is the image centre; SEVA's normalised one is then 0.5."""
    from g4splat_inpainter.backends.seva.generate import normalised_K

    camera = Camera(K=np.array([[40.0, 0, 39.5], [0, 40.0, 31.5], [0, 0, 1]]), width=80, height=64,
                    world_to_camera=np.eye(4))  # fmt: skip
    K = normalised_K(camera)
    np.testing.assert_allclose(K, [[0.5, 0, 0.5], [0, 0.625, 0.5], [0, 0, 1]])
