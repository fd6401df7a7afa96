"""See3D's weights folder (`MVD_weights`): layout, validation, and a tiny random one.

The published layout (a diffusers pipeline folder)::

    model_index.json
    unet/sparse/ema-checkpoint/{config.json, diffusion_pytorch_model.safetensors|.bin}
    unet/single/ema-checkpoint/...        (either or both UNets)
    vae/{config.json, diffusion_pytorch_model.*}                    AutoencoderKL (SD 2.1's)
    text_encoder/{config.json, model.safetensors|pytorch_model.bin}  OpenCLIP-H text tower as CLIPTextModel
    tokenizer/{vocab.json, merges.txt, ...}                          CLIPTokenizer
    scheduler/scheduler_config.json                                  DDIM
    CLIP-ViT-H-14-laion2B-s32B-b79K/{config.json, preprocessor_config.json, model.safetensors|...}
                                                                     full CLIP; its vision tower is read

Each model is built from its folder's config on the meta device and its file's tensor names and
shapes compared with the model's state dict, so `check_weights` finds every missing, renamed,
extra or misshapen tensor without loading a byte of weights.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from g4splat_inpainter.backends.checkpoint import Shapes, check_module_file, module_shapes, read_json
from g4splat_inpainter.backends.see3d.config import See3DUNet
from g4splat_inpainter.backends.tiny_tokenizer import write_tokenizer

UNET_DIR = "unet/{variant}/ema-checkpoint"
IMAGE_ENCODER_DIR = "CLIP-ViT-H-14-laion2B-s32B-b79K"
DIFFUSERS_STEMS = ("diffusion_pytorch_model",)
TRANSFORMERS_STEMS = ("model", "pytorch_model")
# The image encoder folder holds a whole CLIP; only its vision tower and projection are read.
CLIP_TEXT_SIDE = ("text_model.", "text_projection.", "logit_scale")

# The published full-size configs (SD 2.1 base shapes; OpenCLIP ViT-H/14).
FULL_UNET = dict(
    image_size=64, in_channels=9, model_channels=320, out_channels=4, num_res_blocks=2,
    attention_resolutions=[4, 2, 1], channel_mult=[1, 2, 4, 4], num_head_channels=64,
    context_dim=1024, transformer_depth=1,
)  # fmt: skip
FULL_VAE = dict(
    in_channels=3, out_channels=3, latent_channels=4, block_out_channels=[128, 256, 512, 512], layers_per_block=2,
    down_block_types=["DownEncoderBlock2D"] * 4, up_block_types=["UpDecoderBlock2D"] * 4, norm_num_groups=32,
    sample_size=768, scaling_factor=0.18215,
)  # fmt: skip
FULL_TEXT = dict(
    vocab_size=49408, hidden_size=1024, intermediate_size=4096, num_hidden_layers=23, num_attention_heads=16,
    max_position_embeddings=77, hidden_act="gelu", projection_dim=512,
)  # fmt: skip
FULL_VISION = dict(
    hidden_size=1280, intermediate_size=5120, num_hidden_layers=32, num_attention_heads=16, image_size=224,
    patch_size=14, hidden_act="gelu", projection_dim=1024,
)  # fmt: skip
SCHEDULER = dict(
    num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear", clip_sample=False,
    set_alpha_to_one=False, steps_offset=1, prediction_type="v_prediction",
)  # fmt: skip
CLIP_PREPROCESSOR = dict(
    crop_size={"height": 224, "width": 224}, size={"shortest_edge": 224}, do_center_crop=True, do_normalize=True,
    do_resize=True, image_mean=[0.48145466, 0.4578275, 0.40821073], image_std=[0.26862954, 0.26130258, 0.27577711],
    resample=3, image_processor_type="CLIPImageProcessor",
)  # fmt: skip

# Tiny: the same layout and code paths, small enough for CPU tests (a 512 px frame is a 64 x 64
# latent, so the UNet attends only at 1/4 of it).
TINY_UNET = dict(
    image_size=64, in_channels=9, model_channels=32, out_channels=4, num_res_blocks=1,
    attention_resolutions=[4], channel_mult=[1, 1, 2], num_head_channels=16, context_dim=32, transformer_depth=1,
)  # fmt: skip
TINY_VAE = dict(
    in_channels=3, out_channels=3, latent_channels=4, block_out_channels=[8, 8, 16, 16], layers_per_block=1,
    down_block_types=["DownEncoderBlock2D"] * 4, up_block_types=["UpDecoderBlock2D"] * 4, norm_num_groups=4,
    sample_size=64, scaling_factor=0.18215,
)  # fmt: skip
TINY_TEXT = dict(
    vocab_size=514, hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
    max_position_embeddings=77, hidden_act="gelu", projection_dim=32, bos_token_id=512, eos_token_id=513,
    pad_token_id=513,
)  # fmt: skip
TINY_VISION = dict(
    hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2, image_size=224, patch_size=32,
    hidden_act="gelu", projection_dim=32,
)  # fmt: skip


def unet_dir(variant: See3DUNet | str) -> str:
    return UNET_DIR.format(variant=See3DUNet(variant).value)


def check_weights(folder: Path) -> list[str]:
    """Every problem of `folder` as See3D weights (empty: each part loads strictly)."""
    folder = Path(folder)
    problems: list[str] = []
    variants = [v for v in See3DUNet if (folder / unet_dir(v)).is_dir()]
    if not variants:
        problems.append(f"{folder / 'unet'}: no UNet (expected {unet_dir('sparse')}/ and/or {unet_dir('single')}/)")
    for variant in variants:
        _check_unet(folder / unet_dir(variant), problems)
    _check_vae(folder / "vae", problems)
    _check_text_encoder(folder / "text_encoder", problems)
    _check_tokenizer(folder / "tokenizer", problems)
    _check_scheduler(folder / "scheduler", problems)
    _check_image_encoder(folder / IMAGE_ENCODER_DIR, problems)
    return problems


def unet_shapes(config: dict) -> Shapes:
    from g4splat_inpainter.backends.see3d.unet import MultiViewUNet

    with torch.device("meta"):
        return module_shapes(MultiViewUNet.from_config(config))


def _check_unet(folder: Path, problems: list[str]) -> None:
    config = read_json(folder / "config.json", problems)
    if config is None:
        return
    try:
        expected = unet_shapes(config)
    except Exception as exc:
        problems.append(f"{folder / 'config.json'}: not a See3D UNet config ({type(exc).__name__}: {exc})")
        return
    check_module_file(folder, DIFFUSERS_STEMS, expected, problems)


def _check_vae(folder: Path, problems: list[str]) -> None:
    from diffusers import AutoencoderKL

    config = read_json(folder / "config.json", problems)
    if config is None:
        return
    try:
        with torch.device("meta"):
            expected = module_shapes(AutoencoderKL.from_config(config))
    except Exception as exc:
        problems.append(f"{folder / 'config.json'}: not an AutoencoderKL config ({type(exc).__name__}: {exc})")
        return
    check_module_file(folder, DIFFUSERS_STEMS, expected, problems)


def _check_text_encoder(folder: Path, problems: list[str]) -> None:
    from transformers import CLIPTextConfig, CLIPTextModel

    config = read_json(folder / "config.json", problems)
    if config is None:
        return
    try:
        with torch.device("meta"):
            expected = module_shapes(CLIPTextModel(CLIPTextConfig.from_dict(config)))
    except Exception as exc:
        problems.append(f"{folder / 'config.json'}: not a CLIP text config ({type(exc).__name__}: {exc})")
        return
    check_module_file(folder, TRANSFORMERS_STEMS, expected, problems)


def _check_image_encoder(folder: Path, problems: list[str]) -> None:
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    config = read_json(folder / "config.json", problems)
    read_json(folder / "preprocessor_config.json", problems)
    if config is None:
        return
    try:
        vision = CLIPVisionConfig.from_dict(config.get("vision_config", config))
        if "projection_dim" in config:
            vision.projection_dim = config["projection_dim"]
        with torch.device("meta"):
            expected = module_shapes(CLIPVisionModelWithProjection(vision))
    except Exception as exc:
        problems.append(f"{folder / 'config.json'}: not a CLIP config ({type(exc).__name__}: {exc})")
        return
    check_module_file(folder, TRANSFORMERS_STEMS, expected, problems, ignore_prefixes=CLIP_TEXT_SIDE)


def _check_tokenizer(folder: Path, problems: list[str]) -> None:
    if (folder / "tokenizer.json").is_file():
        return
    for name in ("vocab.json", "merges.txt"):
        if not (folder / name).is_file():
            problems.append(f"{folder / name}: missing file (or a tokenizer.json)")


def _check_scheduler(folder: Path, problems: list[str]) -> None:
    config = read_json(folder / "scheduler_config.json", problems)
    if config is None:
        return
    if config.get("prediction_type", "epsilon") not in ("v_prediction", "epsilon"):
        problems.append(f"{folder / 'scheduler_config.json'}: unknown prediction_type {config['prediction_type']!r}")
    if config.get("prediction_type", "epsilon") == "epsilon":
        problems.append(
            f"{folder / 'scheduler_config.json'}: prediction_type 'epsilon' cannot sample with zero-terminal-SNR "
            "betas (See3D predicts v)"
        )


def write_tiny_weights(folder: Path, seed: int = 0) -> None:
    """A tiny random See3D (both UNets) in the published layout."""
    from g4splat_inpainter.backends.quiet import quiet_loading
    from g4splat_inpainter.backends.see3d.models import random_parts

    folder = Path(folder)
    with quiet_loading():
        parts = random_parts("tiny", seed)
        for index, variant in enumerate(See3DUNet):
            unet = parts.unet if index == 0 else random_parts("tiny", seed + 1, unet_only=True).unet
            unet.save_pretrained(folder / unet_dir(variant))
        parts.vae.save_pretrained(folder / "vae")
        parts.text_encoder.save_pretrained(folder / "text_encoder")
        parts.clip_model.save_pretrained(folder / IMAGE_ENCODER_DIR)
    (folder / IMAGE_ENCODER_DIR / "preprocessor_config.json").write_text(json.dumps(CLIP_PREPROCESSOR, indent=2))
    write_tokenizer(folder / "tokenizer")
    (folder / "scheduler").mkdir(parents=True, exist_ok=True)
    scheduler = {"_class_name": "DDIMScheduler", **SCHEDULER}
    (folder / "scheduler" / "scheduler_config.json").write_text(json.dumps(scheduler, indent=2))
    index = {
        "_class_name": "MVDreamPipeline", "vae": ["diffusers", "AutoencoderKL"],
        "unet": ["mv_unet", "MultiViewUNetModel"], "text_encoder": ["transformers", "CLIPTextModel"],
        "tokenizer": ["transformers", "CLIPTokenizer"], "scheduler": ["diffusers", "DDIMScheduler"],
    }  # fmt: skip
    (folder / "model_index.json").write_text(json.dumps(index, indent=2))
