"""A diffusers pipeline folder: validation of every component it lists, and a tiny SD inpainting one.

The layout is diffusers' own: ``model_index.json`` naming each component as
``[library, class]``, and one folder per component with its config and weights. Models
(diffusers and transformers classes) are built from their config on the meta device and their
files' tensors compared with the model's, so a renamed or misshapen tensor is named exactly.
"""

from __future__ import annotations

from pathlib import Path

import torch

from g4splat_inpainter.backends.checkpoint import check_module_file, find_weight_files, module_shapes, read_json
from g4splat_inpainter.backends.tiny_tokenizer import write_tokenizer

DIFFUSERS_STEMS = ("diffusion_pytorch_model", "diffusion_pytorch_model.fp16")
TRANSFORMERS_STEMS = ("model", "pytorch_model", "model.fp16", "pytorch_model.fp16")
TOKENIZERS = ("CLIPTokenizer", "CLIPTokenizerFast", "T5Tokenizer", "T5TokenizerFast")
SCHEDULER_FILE = "scheduler_config.json"


def check_weights(folder: Path) -> list[str]:
    """Every problem of `folder` as a diffusers inpainting pipeline (empty: it loads strictly)."""
    folder = Path(folder)
    problems: list[str] = []
    index = read_json(folder / "model_index.json", problems)
    if index is None:
        return problems
    components = {k: v for k, v in index.items() if not k.startswith("_") and isinstance(v, list) and len(v) == 2}
    for required in ("unet", "vae", "scheduler"):
        if required not in components and not (required == "unet" and "transformer" in components):
            problems.append(f"{folder / 'model_index.json'}: no {required!r} component")
    for name, (library, class_name) in sorted(components.items()):
        if library is None or class_name is None:
            continue
        _check_component(folder / name, library, class_name, problems)
    return problems


def _check_component(folder: Path, library: str, class_name: str, problems: list[str]) -> None:
    if not folder.is_dir():
        problems.append(f"{folder}: missing component folder ({library}.{class_name})")
        return
    if class_name.endswith("Scheduler") or class_name.endswith("SchedulerFast"):
        read_json(folder / SCHEDULER_FILE, problems)
        return
    if class_name in TOKENIZERS:
        if not any((folder / f).is_file() for f in ("tokenizer.json", "vocab.json", "spiece.model")):
            problems.append(f"{folder}: no tokenizer files (tokenizer.json, vocab.json + merges.txt or spiece.model)")
        return
    if class_name.endswith(("ImageProcessor", "FeatureExtractor")):
        read_json(folder / "preprocessor_config.json", problems)
        return
    config = read_json(folder / "config.json", problems)
    if config is None:
        return
    try:
        expected = _expected_shapes(library, class_name, config)
    except Exception as exc:
        problems.append(f"{folder / 'config.json'}: cannot build {library}.{class_name} from it ({type(exc).__name__}: {exc})")
        return
    stems = DIFFUSERS_STEMS if library == "diffusers" else TRANSFORMERS_STEMS
    check_module_file(folder, stems, expected, problems)


def _expected_shapes(library: str, class_name: str, config: dict) -> dict[str, tuple[int, ...]]:
    if library == "diffusers":
        import diffusers

        cls = getattr(diffusers, class_name)
        with torch.device("meta"):
            return module_shapes(cls.from_config(config))
    if library == "transformers":
        import transformers

        cls = getattr(transformers, class_name)
        with torch.device("meta"):
            return module_shapes(cls(cls.config_class.from_dict(config)))
    raise ValueError(f"unknown library {library!r}")


def uses_fp16_variant(folder: Path, component: str, library: str) -> bool:
    """Whether `component` is stored only as the ``fp16`` variant (diffusers' `variant="fp16"`)."""
    stems = DIFFUSERS_STEMS if library == "diffusers" else TRANSFORMERS_STEMS
    plain = [s for s in stems if not s.endswith(".fp16")]
    return find_weight_files(folder / component, plain) is None and find_weight_files(folder / component, stems) is not None


# A tiny SD inpainting pipeline: 9-channel UNet (latent, masked-image latent, mask), 8x VAE.
TINY_UNET = dict(
    sample_size=8, in_channels=9, out_channels=4, layers_per_block=1, block_out_channels=[32, 64],
    down_block_types=["DownBlock2D", "CrossAttnDownBlock2D"], up_block_types=["CrossAttnUpBlock2D", "UpBlock2D"],
    cross_attention_dim=32, attention_head_dim=8, norm_num_groups=32,
)  # fmt: skip
TINY_VAE = dict(
    in_channels=3, out_channels=3, latent_channels=4, block_out_channels=[8, 8, 16, 16], layers_per_block=1,
    down_block_types=["DownEncoderBlock2D"] * 4, up_block_types=["UpDecoderBlock2D"] * 4, norm_num_groups=4,
    sample_size=64,
)  # fmt: skip
TINY_TEXT = dict(
    vocab_size=514, hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
    max_position_embeddings=77, hidden_act="gelu", bos_token_id=512, eos_token_id=513, pad_token_id=513,
)  # fmt: skip
SCHEDULER = dict(
    num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear", clip_sample=False,
    set_alpha_to_one=False, steps_offset=1, prediction_type="epsilon",
)  # fmt: skip


def tiny_pipeline(seed: int = 0):
    """A tiny random `StableDiffusionInpaintPipeline` (CPU, float32)."""
    import tempfile

    from diffusers import AutoencoderKL, DDIMScheduler, StableDiffusionInpaintPipeline, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    torch.manual_seed(seed)
    with tempfile.TemporaryDirectory() as tmp:
        write_tokenizer(Path(tmp))
        tokenizer = CLIPTokenizer.from_pretrained(tmp)
    return StableDiffusionInpaintPipeline(
        vae=AutoencoderKL.from_config(TINY_VAE),
        text_encoder=CLIPTextModel(CLIPTextConfig(**TINY_TEXT)),
        tokenizer=tokenizer,
        unet=UNet2DConditionModel.from_config(TINY_UNET),
        scheduler=DDIMScheduler.from_config(SCHEDULER),
        safety_checker=None,
        feature_extractor=None,
        requires_safety_checker=False,
    )


def write_tiny_weights(folder: Path, seed: int = 0) -> None:
    """A tiny random SD inpainting pipeline folder (diffusers' `save_pretrained` layout)."""
    from g4splat_inpainter.backends.quiet import quiet_loading

    with quiet_loading():
        tiny_pipeline(seed).save_pretrained(Path(folder))
