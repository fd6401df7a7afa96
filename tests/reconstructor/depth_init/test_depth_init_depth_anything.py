"""Depth Anything V2: a tiny random model saved like real weights, loaded by the real code path."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.enums import Preset

from g4splat.core.settings import Settings
from g4splat.depth_init.config import DepthAnythingSettings, DepthBackendKind, DepthInitConfig
from g4splat.depth_init.depth_anything import WEIGHTS_SUBDIR, network_input_size
from g4splat.depth_init.select import BackendUnavailable, resolve_backend
from g4splat.methods.reconstruct import job_config

WEIGHTS_ENV = "G4SPLAT_WEIGHTS_DIR"


def test_input_size_follows_the_original_shorter_side_rule():
    settings = DepthAnythingSettings()
    # The shorter side becomes 518; the other is rounded to a multiple of 14.
    assert network_input_size(640, 480, settings) == (686, 518)
    assert network_input_size(320, 240, settings) == (686, 518)
    assert network_input_size(1080, 1920, settings) == (518, 924)
    w, h = network_input_size(1000, 700, settings)
    assert min(w, h) >= 518 and w % 14 == 0 and h % 14 == 0


@pytest.fixture(scope="module")
def weights_dir(tmp_path_factory):
    transformers = pytest.importorskip("transformers")
    import torch

    backbone = transformers.Dinov2Config(
        hidden_size=32,
        num_hidden_layers=4,
        num_attention_heads=2,
        intermediate_size=64,
        patch_size=14,
        image_size=518,
        out_features=["stage1", "stage2", "stage3", "stage4"],
        reshape_hidden_states=False,
    )
    config = transformers.DepthAnythingConfig(
        backbone_config=backbone,
        neck_hidden_sizes=[16, 16, 16, 16],
        fusion_hidden_size=16,
        head_hidden_size=8,
        reassemble_hidden_size=32,
        patch_size=14,
    )
    torch.manual_seed(0)
    root = tmp_path_factory.mktemp("weights")
    folder = root / WEIGHTS_SUBDIR
    transformers.DepthAnythingForDepthEstimation(config).save_pretrained(folder)
    # The processor settings of the released checkpoints' preprocessor_config.json.
    transformers.DPTImageProcessor(
        do_resize=True,
        size={"height": 518, "width": 518},
        keep_aspect_ratio=True,
        ensure_multiple_of=14,
        resample=3,
        do_pad=False,
        image_mean=[0.485, 0.456, 0.406],
        image_std=[0.229, 0.224, 0.225],
    ).save_pretrained(folder)
    return root


def test_tiny_model_loads_from_the_weights_folder_and_gives_a_full_size_disparity(weights_dir, monkeypatch):
    monkeypatch.delenv(WEIGHTS_ENV, raising=False)
    resolved = resolve_backend(DepthInitConfig(weights_dir=weights_dir))
    assert resolved.note is None and resolved.backend.name == "depth_anything_v2"
    seen_inputs = []
    resolved.backend.model.register_forward_pre_hook(
        lambda module, args, kwargs: seen_inputs.append(tuple(kwargs["pixel_values"].shape)), with_kwargs=True
    )
    image = (np.random.default_rng(0).random((48, 64, 3)) * 255).astype(np.uint8)
    estimate = resolved.backend.estimate(image)
    assert seen_inputs == [(1, 3, 518, 686)]
    assert estimate.kind.value == "disparity"
    assert estimate.shape == (48, 64)
    assert np.isfinite(estimate.values).all() and (estimate.confidence == 1.0).all()


def test_weights_found_through_the_settings(weights_dir, monkeypatch):
    """$G4SPLAT_WEIGHTS_DIR reaches the stage through Settings and the job's config, and only so."""
    monkeypatch.setenv(WEIGHTS_ENV, str(weights_dir))
    assert resolve_backend(DepthInitConfig()).backend.name == "mvs", "a stage reads no environment"
    config = job_config(Preset.TEST, weights_dir=Settings().configured_weights_dir())
    assert config.depth_init.weights_dir == weights_dir
    assert resolve_backend(config.depth_init).backend.name == "depth_anything_v2"
    monkeypatch.delenv(WEIGHTS_ENV)
    assert Settings().configured_weights_dir() is None


def test_without_weights_auto_falls_back_to_mvs_and_says_so(tmp_path, monkeypatch):
    monkeypatch.delenv(WEIGHTS_ENV, raising=False)
    resolved = resolve_backend(DepthInitConfig(weights_dir=tmp_path))
    assert resolved.backend.name == "mvs"
    assert resolved.note is not None and str(tmp_path / WEIGHTS_SUBDIR) in resolved.note
    with pytest.raises(BackendUnavailable, match="weights not found"):
        resolve_backend(DepthInitConfig(weights_dir=tmp_path, backend=DepthBackendKind.DEPTH_ANYTHING_V2))
