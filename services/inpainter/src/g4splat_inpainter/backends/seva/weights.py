"""The SEVA weights folder (``<weights_dir>/seva/``): what it holds, checking it, tiny models.

Layout, as the published parts come:

- ``model.safetensors``: the UNet (stabilityai/stable-virtual-camera on Hugging Face, file
  ``model.safetensors`` for v1.0 or ``modelv1.1.safetensors`` for v1.1, which is also read),
  loaded with strict key matching. Stability AI Non-Commercial License.
- ``vae/``: the SD-2.1 VAE as a diffusers folder (``config.json``,
  ``diffusion_pytorch_model.safetensors``; stabilityai/stable-diffusion-2-1-base, ``vae/``).
- ``image_encoder/``: OpenCLIP ViT-H/14 (laion2b_s32b_b79k) as a transformers folder
  (``config.json``, ``model.safetensors``), e.g. laion/CLIP-ViT-H-14-laion2B-s32B-b79K or the
  ``image_encoder/`` of stabilityai/stable-video-diffusion-img2vid; loaded as
  ``CLIPVisionModelWithProjection`` (a full CLIPModel file loads too; its text tower is unused).
- ``unet_config.json`` (optional): a non-published UNet shape (`SevaUNetConfig`), written for
  tiny test models.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from g4splat_inpainter.backends.checkpoint import (
    check_module_file,
    find_weights_file,
    load_state_dict_file,
    module_shapes,
    read_json,
)
from g4splat_inpainter.backends.quiet import quiet_loading
from g4splat_inpainter.backends.seva.config import UNET_CONFIG_FILE, SevaUNetConfig
from g4splat_inpainter.backends.seva.unet import SevaUNet

UNET_FILES = ("model.safetensors", "modelv1.1.safetensors")
VAE_DIR = "vae"
VAE_WEIGHTS = "diffusion_pytorch_model.safetensors"
IMAGE_ENCODER_DIR = "image_encoder"
IMAGE_ENCODER_WEIGHTS = "model.safetensors"

SD21_VAE_CONFIG: dict[str, Any] = {
    "in_channels": 3,
    "out_channels": 3,
    "down_block_types": ["DownEncoderBlock2D"] * 4,
    "up_block_types": ["UpDecoderBlock2D"] * 4,
    "block_out_channels": [128, 256, 512, 512],
    "layers_per_block": 2,
    "act_fn": "silu",
    "latent_channels": 4,
    "norm_num_groups": 32,
    "sample_size": 768,
    "scaling_factor": 0.18215,
}
TINY_VAE_CONFIG: dict[str, Any] = {
    **SD21_VAE_CONFIG,
    "block_out_channels": [8, 8, 16, 16],
    "layers_per_block": 1,
    "norm_num_groups": 8,
    "sample_size": 64,
}
VIT_H14_CONFIG: dict[str, Any] = {
    "hidden_size": 1280,
    "intermediate_size": 5120,
    "num_hidden_layers": 32,
    "num_attention_heads": 16,
    "patch_size": 14,
    "image_size": 224,
    "projection_dim": 1024,
    "hidden_act": "gelu",
    "layer_norm_eps": 1e-5,
}
TINY_VIT_CONFIG: dict[str, Any] = {
    **VIT_H14_CONFIG,
    "hidden_size": 32,
    "intermediate_size": 64,
    "num_hidden_layers": 2,
    "num_attention_heads": 2,
    "projection_dim": 32,
}
SIZES = ("tiny", "full")
CLIP_TEXT_TOWER = ("text_model.", "text_projection.", "logit_scale", "vision_model.embeddings.position_ids")
"""Tensors of a full CLIPModel file that the image encoder does not take (by design)."""


def unet_file(folder: Path) -> Path | None:
    """The UNet checkpoint in `folder` (``model.safetensors`` first), or None."""
    return find_weights_file(folder, [Path(n).stem for n in UNET_FILES])


def expected_unet_shapes(config: SevaUNetConfig) -> dict[str, tuple[int, ...]]:
    """Key -> shape of the UNet's state dict, built on the meta device (no memory)."""
    with torch.device("meta"):
        return module_shapes(SevaUNet(config))


def _vae_on_meta(config: dict) -> Any:
    from diffusers import AutoencoderKL

    with torch.device("meta"):
        return AutoencoderKL.from_config(config)


def _image_encoder_on_meta(config: dict) -> Any:
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    vision = config.get("vision_config", config)
    with torch.device("meta"):
        return CLIPVisionModelWithProjection(CLIPVisionConfig(**vision))


def _check_part(
    folder: Path,
    build_on_meta: Callable[[dict], Any],
    must_match: tuple[str, int, str],
    stems: list[str],
    problems: list[str],
    ignore_prefixes: tuple[str, ...] = (),
) -> None:
    """Check a sub-model folder (config.json + weights) against the model its config builds, and
    one config field (name, value, what it must equal) against the UNet."""
    config = read_json(folder / "config.json", problems)
    if config is None:
        return
    model = build_on_meta(config)
    field, wanted, what = must_match
    if int(getattr(model.config, field)) != wanted:
        problems.append(f"{folder / 'config.json'}: {field} {getattr(model.config, field)} but {what} is {wanted}")
    check_module_file(folder, stems, module_shapes(model), problems, ignore_prefixes=ignore_prefixes)


def check_weights(folder: Path) -> list[str]:
    """Every problem of a SEVA weights folder, each naming the file and the tensor; [] = usable."""
    folder = Path(folder)
    if not folder.is_dir():
        return [f"{folder}: no such folder (it should hold model.safetensors, vae/ and image_encoder/)"]
    problems: list[str] = []
    try:
        unet_config = SevaUNetConfig.for_folder(folder)
    except ValueError as exc:
        return [str(exc)]
    check_module_file(folder, [Path(n).stem for n in UNET_FILES], expected_unet_shapes(unet_config), problems)

    _check_part(
        folder / VAE_DIR, _vae_on_meta, ("latent_channels", unet_config.out_channels, "the UNet's out_channels"),
        [Path(VAE_WEIGHTS).stem], problems,
    )  # fmt: skip
    _check_part(
        folder / IMAGE_ENCODER_DIR, _image_encoder_on_meta, ("projection_dim", unet_config.context_dim, "the UNet's context_dim"),
        [Path(IMAGE_ENCODER_WEIGHTS).stem, "pytorch_model"], problems, ignore_prefixes=CLIP_TEXT_TOWER,
    )  # fmt: skip
    return problems


def load_models(folder: Path) -> tuple[SevaUNet, Any, Any]:
    """(UNet, VAE, image encoder) from a folder that passed `check_weights`, on the CPU."""
    from diffusers import AutoencoderKL
    from transformers import CLIPVisionModelWithProjection

    folder = Path(folder)
    with torch.device("meta"):
        unet = SevaUNet(SevaUNetConfig.for_folder(folder))
    unet.load_state_dict(load_state_dict_file(unet_file(folder)), strict=True, assign=True)
    with quiet_loading():
        vae = AutoencoderKL.from_pretrained(folder / VAE_DIR)
        encoder = CLIPVisionModelWithProjection.from_pretrained(folder / IMAGE_ENCODER_DIR)
    return unet, vae, encoder


def random_state_dict(shapes: dict[str, tuple[int, ...]], seed: int) -> dict[str, torch.Tensor]:
    """Random tensors for `shapes` that depend only on the key names, shapes and seed (not on
    how the modules are built): weights ~ N(0, 1/fan_in), norm scales ~ 1, biases small."""
    generator = torch.Generator().manual_seed(seed)
    state = {}
    for key in sorted(shapes):
        shape = shapes[key]
        noise = torch.randn(shape, generator=generator)
        if key.endswith("bias"):
            state[key] = 0.02 * noise
        elif len(shape) == 1:
            state[key] = 1.0 + 0.1 * noise
        else:
            fan_in = int(torch.Size(shape[1:]).numel())
            state[key] = noise / fan_in**0.5
    return state


def random_models(size: str, seed: int = 0) -> tuple[SevaUNet, Any, Any]:
    """(UNet, VAE, image encoder) with random weights at size "tiny" or "full"."""
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    from diffusers import AutoencoderKL
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    config = SevaUNetConfig.tiny() if size == "tiny" else SevaUNetConfig()
    unet = SevaUNet(config)
    unet.load_state_dict(random_state_dict(expected_unet_shapes(config), seed))
    torch.manual_seed(seed)
    vae = AutoencoderKL.from_config(TINY_VAE_CONFIG if size == "tiny" else SD21_VAE_CONFIG)
    encoder = CLIPVisionModelWithProjection(CLIPVisionConfig(**(TINY_VIT_CONFIG if size == "tiny" else VIT_H14_CONFIG)))
    return unet, vae, encoder


def write_tiny_weights(folder: Path, seed: int = 0) -> None:
    """A tiny random SEVA in the published layout (plus `unet_config.json` for its shape)."""
    from safetensors.torch import save_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    unet, vae, encoder = random_models("tiny", seed)
    partial = folder / f".{UNET_FILES[0]}.partial"
    save_file({k: v.contiguous() for k, v in unet.state_dict().items()}, str(partial))
    partial.replace(folder / UNET_FILES[0])
    unet.config.save(folder)
    with quiet_loading():
        vae.save_pretrained(folder / VAE_DIR, safe_serialization=True)
        encoder.save_pretrained(folder / IMAGE_ENCODER_DIR, safe_serialization=True)


__all__ = ["UNET_CONFIG_FILE", "check_weights", "load_models", "random_models", "write_tiny_weights"]
