"""See3D's sampler and pre-processing settings, with the values of the released code.

Read from the environment (prefix ``G4SPLAT_SEE3D_``) by the backend when it loads, so an
operator chooses the UNet (`sparse` or `single`) per worker.
"""

from __future__ import annotations

from enum import Enum

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class See3DUNet(str, Enum):
    """Which published UNet runs: `sparse` (several reference views, G4Splat's) or `single` (one)."""

    SPARSE = "sparse"
    SINGLE = "single"


class See3DSettings(BaseSettings):
    """See3D inference settings (Ma et al., CVPR 2025, and its released `inference.py`)."""

    model_config = SettingsConfigDict(env_prefix="G4SPLAT_SEE3D_", extra="ignore", frozen=True)

    unet: See3DUNet = Field(See3DUNet.SPARSE, description="The UNet folder unet/<unet>/ema-checkpoint that runs.")
    image_size: int = Field(
        512, ge=64, multiple_of=64, description="Side of the square frames the model sees, pixels (released: 512)."
    )
    num_inference_steps: int = Field(50, ge=1, description="DDIM steps (released: 50); a request may ask for others.")
    guidance_scale: float = Field(
        2.0,
        ge=0,
        description="Classifier-free guidance g of (1 + g) * cond - g * uncond (released: 2.0); 0 runs the "
        "conditional branch alone. A request may ask for another.",
    )
    image_embed_scale: float = Field(
        0.2, description="Weight of the first frame's CLIP image embedding added to the prompt embedding (released: 0.2)."
    )
    condition_time_ratio: int = Field(
        5, ge=1, description="The visual condition is noised to timestep t // ratio at step t (released: 5)."
    )
    blend_peak_t: float = Field(
        200.0, description="Condition timestep at and above which the noised condition replaces the latent (released: 200)."
    )
    blend_knee_t: float = Field(
        60.0, description="Condition timestep where the blend weight's slow linear decay turns exponential (released: 60)."
    )
    blend_knee_weight: float = Field(0.8, ge=0, le=1, description="Blend weight at the knee (released: 0.8).")
    blend_decay_rate: float = Field(0.075, ge=0, description="Exponential decay rate below the knee, per timestep (released: 0.075).")
    mask_threshold: float = Field(
        0.9, ge=0, le=1, description="A resized mask pixel counts as seen above this fraction of white (released: 0.9)."
    )
    reference_timesteps: bool = Field(
        False,
        description="Step through the released code's timesteps, arange(999, 0, -(999 // N)) (53 for N = 50), "
        "instead of diffusers' trailing spacing (exactly N, from 999). Both use DDIM's stride 1000 // N.",
    )
    carry_last_completion: bool = Field(
        True,
        description="When a request is split into groups (memory budget), each later group also re-completes the "
        "previous group's last target from its completion, tying the groups together (as the released code does).",
    )
