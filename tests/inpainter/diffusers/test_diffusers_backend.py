"""The generic diffusers backend on a tiny random SD inpainting pipeline folder."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import CameraSpec, InpaintImages, InpaintParameters, InpaintRequest, TargetView
from safetensors.torch import load_file, save_file

from g4splat_inpainter.backends import BackendUnavailable, load_backend
from g4splat_inpainter.backends.diffusers.backend import Backend, repaint_mask, working_size
from g4splat_inpainter.runtime import RuntimeOptions
from g4splat_inpainter.weights import check_weights, write_tiny_weights

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def weights_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    write_tiny_weights(InpainterBackend.DIFFUSERS, root / "diffusers")
    return root


def _request(n, seed=2):
    camera = Camera(K=intrinsics_from_fov(40, 30, 60.0), width=40, height=30, world_to_camera=np.eye(4))
    spec = CameraSpec.from_camera(camera)
    return InpaintRequest(
        request_id="rq", job_id="job", backend=InpainterBackend.DIFFUSERS, seed=seed,
        targets=[TargetView(image=f"t/{i}.png", mask=f"m/{i}.png", camera=spec) for i in range(n)],
        parameters=InpaintParameters(num_inference_steps=2),
    )  # fmt: skip


def _images(n):
    rng = np.random.default_rng(1)
    seen = np.ones((30, 40), dtype=bool)
    seen[10:20, 10:30] = False
    return InpaintImages(
        references=(),
        targets=tuple(rng.integers(0, 256, (30, 40, 3), dtype=np.uint8) for _ in range(n)),
        seen=(seen, np.ones((30, 40), dtype=bool))[:n],
    )


def test_mask_polarity_is_converted_and_sizes_keep_the_aspect():
    seen = np.array([[True, False]])
    assert np.asarray(repaint_mask(seen)).tolist() == [[0, 255]]
    assert working_size(40, 30, 512) == (512, 384)
    assert working_size(300, 1000, 1024) == (304, 1024)


def test_tiny_pipeline_passes_the_check_and_completes_targets(weights_dir):
    assert check_weights(InpainterBackend.DIFFUSERS, weights_dir / "diffusers") == []
    backend = load_backend(InpainterBackend.DIFFUSERS, weights_dir)
    assert backend.native_resolution() == 64
    images = _images(2)
    out = backend.inpaint(_request(2), images)
    assert [o.shape for o in out] == [(30, 40, 3)] * 2
    seen = images.seen[0]
    np.testing.assert_array_equal(out[0][seen], images.targets[0][seen])
    assert not np.array_equal(out[0][~seen], images.targets[0][~seen])
    np.testing.assert_array_equal(out[1], images.targets[1])  # nothing to paint
    np.testing.assert_array_equal(backend.inpaint(_request(2), images)[0], out[0])


def test_a_renamed_unet_tensor_is_named(weights_dir, tmp_path):
    broken = tmp_path / "diffusers"
    shutil.copytree(weights_dir / "diffusers", broken)
    file = broken / "unet" / "diffusion_pytorch_model.safetensors"
    state = load_file(file)
    state["conv_in.weight_old"] = state.pop("conv_in.weight")
    save_file(state, file)
    problems = check_weights(InpainterBackend.DIFFUSERS, broken)
    assert any(f"{file}: missing tensor conv_in.weight" in p for p in problems)
    with pytest.raises(BackendUnavailable, match="conv_in.weight"):
        load_backend(InpainterBackend.DIFFUSERS, tmp_path)


def test_a_missing_component_is_named(weights_dir, tmp_path):
    broken = tmp_path / "diffusers"
    shutil.copytree(weights_dir / "diffusers", broken)
    shutil.rmtree(broken / "text_encoder")
    assert check_weights(InpainterBackend.DIFFUSERS, broken) == [
        f"{broken / 'text_encoder'}: missing component folder (transformers.CLIPTextModel)"
    ]


def test_from_random_tiny_is_loaded():
    backend = Backend.from_random("tiny", RuntimeOptions(), seed=0)
    assert backend.inpaint(_request(1), _images(1))[0].shape == (30, 40, 3)
