"""Sizes and sampler settings of ViewCrafter, with the published variants as presets.

The defaults are the release's `configs/inference_pvd_1024.yaml` and `inference.py` flags
(ViewCrafter_25: 25 frames of 576x1024). A weights folder may hold a ``config.json`` naming a
variant and overriding any field; without one the folder is read as ViewCrafter_25.
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

CONFIG_FILE = "config.json"

# The UNet's cross-attention splits its context after this many text tokens (a constant of the
# reference, which the OpenCLIP text tower's context length must equal).
TEXT_TOKENS = 77


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class UNetConfig(_Frozen):
    """The 3D (video) UNet: DynamiCrafter's `openaimodel3d.UNetModel`."""

    in_channels: int = Field(8, description="Noisy latent (4) + latent of the renders (4).")
    out_channels: int = Field(4, description="The v-prediction, one latent per frame.")
    model_channels: int = Field(320, description="Channels of the first level.")
    channel_mult: tuple[int, ...] = Field((1, 2, 4, 4), description="Channel multiplier per level.")
    num_res_blocks: int = Field(2, description="Residual blocks per level.")
    attention_resolutions: tuple[int, ...] = Field(
        (4, 2, 1), description="Downsampling factors whose levels carry spatial and temporal attention."
    )
    num_head_channels: int = Field(64, description="Channels per attention head.")
    transformer_depth: int = Field(1, description="Transformer blocks per attention layer.")
    context_dim: int = Field(1024, description="Width of the text and image tokens.")
    init_attn_heads: int = Field(
        8, description="Heads of the temporal attention after the input convolution (a constant of the reference)."
    )
    default_fs: int = Field(10, description="Frame stride the fps embedding sees when none is given.")


class AutoencoderConfig(_Frozen):
    """The KL autoencoder of Stable Diffusion, applied to each frame."""

    ch: int = 128
    ch_mult: tuple[int, ...] = (1, 2, 4, 4)
    num_res_blocks: int = 2
    z_channels: int = 4
    embed_dim: int = 4
    scale_factor: float = Field(0.18215, description="Latents are scaled by this before diffusion.")


class TextTowerConfig(_Frozen):
    """OpenCLIP ViT-H-14 text transformer; its penultimate layer is the text context."""

    vocab_size: int = 49408
    context_length: int = TEXT_TOKENS
    width: int = 1024
    layers: int = 24
    heads: int = 16
    mlp_ratio: float = 4.0
    embed_dim: int = Field(1024, description="Columns of the (unused) text projection.")


class VisionTowerConfig(_Frozen):
    """OpenCLIP ViT-H-14 image transformer; all its last-layer tokens feed the resampler."""

    image_size: int = 224
    patch_size: int = 14
    width: int = 1280
    layers: int = 32
    heads: int = 16
    mlp_ratio: float = 4.0
    embed_dim: int = Field(1024, description="Columns of the (unused) pooled projection.")


class ResamplerConfig(_Frozen):
    """The perceiver resampler turning the image tokens into UNet context (IP-Adapter style)."""

    dim: int = 1024
    depth: int = 4
    dim_head: int = 64
    heads: int = 12
    num_queries: int = Field(16, description="Queries per frame.")
    embedding_dim: int = Field(1280, description="Width of the image tokens (the vision tower's width).")
    output_dim: int = 1024
    ff_mult: int = 4
    video_length: int = Field(16, description="Frames the queries were learned for (16 x 16 = 256 tokens).")


class ScheduleConfig(_Frozen):
    """The training noise schedule and the latent rescaling DynamiCrafter trains with."""

    timesteps: int = 1000
    linear_start: float = 0.00085
    linear_end: float = 0.012
    zero_terminal_snr: bool = Field(True, description="Betas rescaled to zero terminal SNR (Lin et al. 2024).")
    base_scale: float = Field(0.3, description="Dynamic latent rescale at large t (0.7 for 320x512).")
    turning_step: int = Field(400, description="Steps over which the rescale falls from 1 to base_scale.")


class SamplingConfig(_Frozen):
    """The reference's inference flags (`configs/infer_config.py`); a request's
    `num_inference_steps` and `guidance_scale`, when set, override `steps` and `guidance_scale`."""

    steps: int = Field(50, ge=1, description="DDIM steps.")
    guidance_scale: float = Field(7.5, ge=0, description="Text and image classifier-free guidance.")
    eta: float = Field(1.0, ge=0, description="DDIM eta (1.0: as stochastic as DDPM, the release's default).")
    guidance_rescale: float = Field(0.7, ge=0, le=1, description="Guidance rescale (Lin et al. 2024, sec. 3.4).")
    frame_stride: int = Field(10, description="The fps condition of the UNet ('Fixed' in the release).")
    prompt: str = Field("Rotating view of a scene", description="The release's fixed prompt.")


class ViewCrafterConfig(_Frozen):
    """One ViewCrafter model: its sizes, its clip length and resolution, and its sampler."""

    variant: str = Field("viewcrafter_25", description="Name of the published variant (or 'tiny').")
    frames: int = Field(25, ge=2, description="Frames per clip: the first is a real photo, the rest targets.")
    height: int = Field(576, description="Pixel height of a frame.")
    width: int = Field(1024, description="Pixel width of a frame.")
    unet: UNetConfig = UNetConfig()
    autoencoder: AutoencoderConfig = AutoencoderConfig()
    text: TextTowerConfig = TextTowerConfig()
    vision: VisionTowerConfig = VisionTowerConfig()
    resampler: ResamplerConfig = ResamplerConfig()
    schedule: ScheduleConfig = ScheduleConfig()
    sampling: SamplingConfig = SamplingConfig()

    @model_validator(mode="after")
    def _consistent(self) -> ViewCrafterConfig:
        factor = self.latent_factor
        if self.height % factor or self.width % factor:
            raise ValueError(f"frame size {self.height}x{self.width} is not a multiple of the latent factor {factor}")
        if self.text.context_length != TEXT_TOKENS:
            raise ValueError(f"the UNet reads exactly {TEXT_TOKENS} text tokens, got context_length {self.text.context_length}")
        if self.text.width != self.unet.context_dim or self.resampler.output_dim != self.unet.context_dim:
            raise ValueError("text width and resampler output_dim must equal unet.context_dim")
        if self.resampler.embedding_dim != self.vision.width:
            raise ValueError("resampler.embedding_dim must equal vision.width")
        return self

    @property
    def latent_factor(self) -> int:
        """Pixels per latent cell along each axis (8 for the released autoencoder)."""
        return 2 ** (len(self.autoencoder.ch_mult) - 1)

    @property
    def checkpoint_file(self) -> str:
        """The file name of the Lightning checkpoint in the variant's Hugging Face repository."""
        return SPARSE_CHECKPOINT if self.variant == "viewcrafter_25_sparse" else CHECKPOINT


CHECKPOINT = "model.ckpt"
SPARSE_CHECKPOINT = "model_sparse.ckpt"

VIEWCRAFTER_25 = ViewCrafterConfig()
VARIANTS: dict[str, ViewCrafterConfig] = {
    "viewcrafter_25": VIEWCRAFTER_25,
    "viewcrafter_25_sparse": VIEWCRAFTER_25.model_copy(update={"variant": "viewcrafter_25_sparse"}),
    "viewcrafter_16": VIEWCRAFTER_25.model_copy(update={"variant": "viewcrafter_16", "frames": 16}),
    "viewcrafter_25_512": VIEWCRAFTER_25.model_copy(
        update={
            "variant": "viewcrafter_25_512",
            "height": 320,
            "width": 512,
            "schedule": ScheduleConfig(base_scale=0.7),
        }
    ),
}

TINY = ViewCrafterConfig(
    variant="tiny",
    frames=4,
    height=32,
    width=48,
    unet=UNetConfig(
        model_channels=32,
        channel_mult=(1, 2),
        num_res_blocks=1,
        attention_resolutions=(1, 2),
        num_head_channels=16,
        context_dim=32,
    ),
    autoencoder=AutoencoderConfig(ch=32, ch_mult=(1, 1, 1, 1), num_res_blocks=1),
    text=TextTowerConfig(vocab_size=514, width=32, layers=2, heads=2, embed_dim=16),
    vision=VisionTowerConfig(patch_size=56, width=64, layers=2, heads=2, embed_dim=16),
    resampler=ResamplerConfig(
        dim=32, depth=1, dim_head=16, heads=2, num_queries=4, embedding_dim=64, output_dim=32, ff_mult=2, video_length=4
    ),
    # A smoke-test model: ten steps keep the test preset's loops within seconds on a CPU.
    sampling=SamplingConfig(steps=10),
)


def preset(size: str) -> ViewCrafterConfig:
    """'tiny' or 'full' (ViewCrafter_25), or the name of a published variant."""
    if size == "tiny":
        return TINY
    if size == "full":
        return VIEWCRAFTER_25
    if size in VARIANTS:
        return VARIANTS[size]
    raise ValueError(f"unknown ViewCrafter size {size!r}: tiny, full or one of {', '.join(VARIANTS)}")


def read_config(folder: Path) -> ViewCrafterConfig:
    """The config of a weights folder: its ``config.json`` (a variant name plus overrides of any
    field), or ViewCrafter_25 when there is none.

    Raises:
        ValueError: the file is not valid JSON or names an unknown variant or field.
    """
    path = Path(folder) / CONFIG_FILE
    if not path.is_file():
        return VIEWCRAFTER_25
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    base = preset(str(data.get("variant", "viewcrafter_25")))
    merged = _deep_merge(base.model_dump(), data)
    return ViewCrafterConfig.model_validate(merged)


def _deep_merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for key, value in override.items():
        out[key] = _deep_merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out
