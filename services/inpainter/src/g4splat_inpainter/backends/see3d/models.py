"""See3D's parts: loaded from a weights folder, or built with random weights (tests, GPU check)."""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from g4splat_inpainter.backends.checkpoint import find_weights_file, load_state_dict_file
from g4splat_inpainter.backends.quiet import quiet_loading
from g4splat_inpainter.backends.see3d import weights as layout
from g4splat_inpainter.backends.see3d.config import See3DUNet
from g4splat_inpainter.backends.see3d.sampler import ClipPreprocess, See3DModels
from g4splat_inpainter.backends.see3d.unet import MultiViewUNet
from g4splat_inpainter.backends.tiny_tokenizer import write_tokenizer
from g4splat_inpainter.runtime import RuntimeOptions

SIZES = ("tiny", "full")


@dataclass
class RandomParts:
    """Freshly initialised parts; `clip_model` is a whole CLIP (the published image encoder file)."""

    unet: MultiViewUNet
    vae: nn.Module | None = None
    text_encoder: nn.Module | None = None
    clip_model: nn.Module | None = None
    image_encoder: nn.Module | None = None


def random_parts(size: str, seed: int = 0, *, unet_only: bool = False, whole_clip: bool = True) -> RandomParts:
    """Randomly initialised See3D parts at `size` ('tiny' or 'full'), seeded."""
    from diffusers import AutoencoderKL
    from transformers import (
        CLIPConfig,
        CLIPModel,
        CLIPTextConfig,
        CLIPTextModel,
        CLIPVisionConfig,
        CLIPVisionModelWithProjection,
    )

    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    tiny = size == "tiny"
    torch.manual_seed(seed)
    unet = MultiViewUNet.from_config(layout.TINY_UNET if tiny else layout.FULL_UNET)
    if unet_only:
        return RandomParts(unet=unet)
    vae = AutoencoderKL.from_config(layout.TINY_VAE if tiny else layout.FULL_VAE)
    text_config = CLIPTextConfig(**(layout.TINY_TEXT if tiny else layout.FULL_TEXT))
    text_encoder = CLIPTextModel(text_config)
    vision = layout.TINY_VISION if tiny else layout.FULL_VISION
    if whole_clip:
        clip_config = CLIPConfig(
            text_config=text_config.to_dict(), vision_config=vision, projection_dim=vision["projection_dim"]
        )
        clip_model = CLIPModel(clip_config)
        return RandomParts(unet=unet, vae=vae, text_encoder=text_encoder, clip_model=clip_model)
    image_encoder = CLIPVisionModelWithProjection(CLIPVisionConfig(**vision))
    return RandomParts(unet=unet, vae=vae, text_encoder=text_encoder, image_encoder=image_encoder)


def random_models(size: str, runtime: RuntimeOptions, seed: int = 0) -> See3DModels:
    """A complete See3D with random weights, placed per `runtime` (the tokenizer is byte-level)."""
    from transformers import CLIPTokenizer

    with quiet_loading():
        parts = random_parts(size, seed, whole_clip=False)
    with tempfile.TemporaryDirectory() as tmp:
        write_tokenizer(Path(tmp))
        tokenizer = CLIPTokenizer.from_pretrained(tmp)
    models = See3DModels(
        unet=parts.unet, vae=parts.vae, text_encoder=parts.text_encoder, tokenizer=tokenizer,
        image_encoder=parts.image_encoder, clip=ClipPreprocess(), scheduler_config=dict(layout.SCHEDULER),
        runtime=runtime,
    )  # fmt: skip
    with quiet_loading():
        models.place()
    return models


def load_models(folder: Path, variant: See3DUNet, runtime: RuntimeOptions) -> See3DModels:
    """See3D from a weights folder that `weights.check_weights` passed; every part loads strictly.

    Raises:
        FileNotFoundError: the folder has no `variant` UNet.
    """
    from diffusers import AutoencoderKL
    from transformers import CLIPTextModel, CLIPTokenizer, CLIPVisionModelWithProjection

    folder = Path(folder)
    unet_folder = folder / layout.unet_dir(variant)
    unet_file = find_weights_file(unet_folder, layout.DIFFUSERS_STEMS)
    if unet_file is None:
        raise FileNotFoundError(f"no {variant.value} UNet in {unet_folder}")
    with torch.device("meta"):
        unet = MultiViewUNet.from_config(json.loads((unet_folder / "config.json").read_text()))
    unet.load_state_dict(load_state_dict_file(unet_file), strict=True, assign=True)
    dtype = runtime.torch_dtype()
    with quiet_loading():
        vae = AutoencoderKL.from_pretrained(folder / "vae", torch_dtype=dtype, low_cpu_mem_usage=False)
        text_encoder = CLIPTextModel.from_pretrained(folder / "text_encoder", dtype=dtype)
        image_encoder = CLIPVisionModelWithProjection.from_pretrained(folder / layout.IMAGE_ENCODER_DIR, dtype=dtype)
        tokenizer = CLIPTokenizer.from_pretrained(folder / "tokenizer")
    tokenizer.model_max_length = min(tokenizer.model_max_length, text_encoder.config.max_position_embeddings)
    preprocessor = json.loads((folder / layout.IMAGE_ENCODER_DIR / "preprocessor_config.json").read_text())
    models = See3DModels(
        unet=unet, vae=vae, text_encoder=text_encoder, tokenizer=tokenizer, image_encoder=image_encoder,
        clip=_clip_preprocess(preprocessor),
        scheduler_config=json.loads((folder / "scheduler" / "scheduler_config.json").read_text()),
        runtime=runtime,
    )  # fmt: skip
    with quiet_loading():
        models.place()
    return models


def _clip_preprocess(config: dict) -> ClipPreprocess:
    size = config.get("size", 224)
    crop = config.get("crop_size", 224)
    return ClipPreprocess(
        size=int(size.get("shortest_edge", 224) if isinstance(size, dict) else size),
        crop=int(crop.get("height", 224) if isinstance(crop, dict) else crop),
        mean=tuple(config.get("image_mean", ClipPreprocess.mean)),
        std=tuple(config.get("image_std", ClipPreprocess.std)),
    )
