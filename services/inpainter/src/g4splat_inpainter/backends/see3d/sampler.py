"""See3D's sampler: DDIM over all reference and target frames of a request at once.

Per step t (Ma et al. 2025, and the released pipeline):
- the reference latents are reset to their clean encodings (they are known);
- each target's visual condition (its render's latent) is noised to t // 5 and blended with the
  current latent by a weight that falls from 1 (t // 5 >= 200) to ~0 (t -> 0), so early steps
  follow the render and late steps the model;
- the UNet sees [latent, condition, mask] (9 channels); the unconditional branch has the
  targets' conditions and masks zeroed; guidance is (1 + g) * cond - g * uncond;
- DDIM (trailing timesteps, zero-terminal-SNR betas) steps every frame.

The context of every frame is the prompt's text embedding plus 0.2 x the CLIP image embedding of
the first frame (the first reference), repeated over the 77 tokens.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from diffusers import AutoencoderKL, DDIMScheduler
from torch import nn

from g4splat_inpainter.backends.see3d.config import See3DSettings
from g4splat_inpainter.backends.see3d.unet import MultiViewUNet
from g4splat_inpainter.runtime import RuntimeOptions


@dataclass(frozen=True)
class ClipPreprocess:
    """CLIP image normalisation (`preprocessor_config.json`): resize short side, centre crop."""

    size: int = 224
    crop: int = 224
    mean: tuple[float, float, float] = (0.48145466, 0.4578275, 0.40821073)
    std: tuple[float, float, float] = (0.26862954, 0.26130258, 0.27577711)

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        """[N, 3, H, W] in [0, 1] -> [N, 3, crop, crop] normalised."""
        h, w = images.shape[-2:]
        scale = self.size / min(h, w)
        size = (max(self.crop, round(h * scale)), max(self.crop, round(w * scale)))
        resized = F.interpolate(images, size=size, mode="bicubic", align_corners=False, antialias=True)
        top, left = (size[0] - self.crop) // 2, (size[1] - self.crop) // 2
        crop = resized[..., top : top + self.crop, left : left + self.crop]
        mean = torch.tensor(self.mean, device=images.device, dtype=images.dtype)[:, None, None]
        std = torch.tensor(self.std, device=images.device, dtype=images.dtype)[:, None, None]
        return (crop - mean) / std


@dataclass
class See3DModels:
    """The loaded parts of See3D; `runtime` says where they run."""

    unet: MultiViewUNet
    vae: AutoencoderKL
    text_encoder: nn.Module
    tokenizer: Any
    image_encoder: nn.Module
    clip: ClipPreprocess
    scheduler_config: dict
    runtime: RuntimeOptions

    def place(self) -> None:
        """Cast to the runtime dtype; move to the device unless offloading (then per use)."""
        dtype = self.runtime.torch_dtype()
        home = "cpu" if self.runtime.cpu_offload else self.runtime.device
        for module in self.modules():
            module.to(device=home, dtype=dtype).eval().requires_grad_(False)
        if self.runtime.vae_slicing:
            self.vae.enable_slicing()
        if self.runtime.vae_tiling:
            self.vae.enable_tiling()

    def modules(self) -> tuple[nn.Module, ...]:
        return (self.unet, self.vae, self.text_encoder, self.image_encoder)

    @contextlib.contextmanager
    def running(self, module: nn.Module) -> Iterator[nn.Module]:
        """`module` on the runtime device for the block (moved back after it with CPU offload)."""
        if not self.runtime.cpu_offload:
            yield module
            return
        module.to(self.runtime.device)
        try:
            yield module
        finally:
            module.to("cpu")
            if self.runtime.on_cuda:
                torch.cuda.empty_cache()


def condition_blend_weight(t: torch.Tensor, settings: See3DSettings) -> torch.Tensor:
    """Weight of the noised visual condition against the current latent at condition timestep `t`.

    1 at and above `blend_peak_t`, linear down to `blend_knee_weight` at `blend_knee_t`, then
    exponential decay towards 0.
    """
    t = t.float()
    peak, knee, at_knee = settings.blend_peak_t, settings.blend_knee_t, settings.blend_knee_weight
    linear = 1.0 - (1.0 - at_knee) * (peak - t) / (peak - knee)
    decay = at_knee * torch.exp(-settings.blend_decay_rate * (knee - t))
    return torch.where(t >= knee, linear, decay).clamp(0.0, 1.0)


def make_scheduler(config: dict) -> DDIMScheduler:
    """DDIM from the folder's scheduler config with trailing timesteps and zero-terminal-SNR betas."""
    return DDIMScheduler.from_config(config, timestep_spacing="trailing", rescale_betas_zero_snr=True)


def sampling_timesteps(scheduler: DDIMScheduler, steps: int, settings: See3DSettings) -> torch.Tensor:
    """The timesteps of `steps` DDIM steps (sets the scheduler's step count too)."""
    scheduler.set_timesteps(steps)
    if settings.reference_timesteps:
        last = scheduler.config.num_train_timesteps - 1
        return torch.arange(last, 0, -(last // steps), dtype=torch.long)
    return scheduler.timesteps


def _randn(shape: tuple[int, ...], generator: torch.Generator, like: torch.Tensor) -> torch.Tensor:
    return torch.randn(shape, generator=generator, dtype=torch.float32).to(device=like.device, dtype=like.dtype)


@torch.no_grad()
def encode_context(models: See3DModels, prompt: str, first_frame: torch.Tensor, settings: See3DSettings) -> torch.Tensor:
    """[1, 77, C]: text embedding of `prompt` + scale x CLIP image embedding of `first_frame`.

    Args:
        first_frame: [1, 3, S, S] in [-1, 1].
    """
    device, dtype = models.runtime.device, models.runtime.torch_dtype()
    tokens = models.tokenizer(
        [prompt], padding="max_length", max_length=models.tokenizer.model_max_length, truncation=True, return_tensors="pt"
    ).input_ids.to(device)
    with models.running(models.text_encoder) as text_encoder:
        text = text_encoder(tokens)[0].to(dtype)
    pixels = models.clip(((first_frame + 1.0) / 2.0).to(device=device, dtype=torch.float32)).to(dtype)
    with models.running(models.image_encoder) as image_encoder:
        image = image_encoder(pixel_values=pixels).image_embeds.to(dtype)
    return text + settings.image_embed_scale * image[:, None, :]


@torch.no_grad()
def sample(
    models: See3DModels,
    frames: torch.Tensor,
    masks: torch.Tensor,
    num_references: int,
    *,
    prompt: str,
    steps: int,
    guidance_scale: float,
    generator: torch.Generator,
    settings: See3DSettings,
) -> torch.Tensor:
    """Complete the target frames of one group.

    Args:
        frames: [F, 3, S, S] in [-1, 1]: the `num_references` references first, then the targets.
        masks: [F, 1, S, S] in {0, 1}, 1 = keep (ones for the references).
        num_references: K; frames K: are completed.
        prompt: text prompt ("" in G4Splat).
        steps: DDIM steps.
        guidance_scale: g of (1 + g) * cond - g * uncond; 0 skips the unconditional branch.
        generator: the CPU generator every noise tensor is drawn from.
    Returns:
        [F - K, 3, S, S] in [0, 1], the completed targets.
    """
    device, dtype = models.runtime.device, models.runtime.torch_dtype()
    k, total = num_references, frames.shape[0]
    frames = frames.to(device=device, dtype=dtype)
    context = encode_context(models, prompt, frames[:1], settings)
    with models.running(models.vae) as vae:
        scaling = vae.config.scaling_factor
        posterior = vae.encode(frames).latent_dist
        clean = posterior.mean + posterior.std * _randn(tuple(posterior.mean.shape), generator, posterior.mean)
        clean = clean * scaling
    latent_size = clean.shape[-2:]
    mask_latents = F.interpolate(masks.to(device=device, dtype=dtype), size=latent_size, mode="nearest")
    scheduler = make_scheduler(models.scheduler_config)
    timesteps = sampling_timesteps(scheduler, steps, settings)
    latents = _randn(tuple(clean.shape), generator, clean) * scheduler.init_noise_sigma
    unconditional = guidance_scale != 0.0
    zeros_after_refs = torch.ones(total, 1, 1, 1, device=device, dtype=dtype)
    zeros_after_refs[k:] = 0
    uncond_condition = clean * zeros_after_refs
    uncond_mask = mask_latents * zeros_after_refs
    batch_context = context.expand(total * (2 if unconditional else 1), -1, -1)
    with models.running(models.unet) as unet:
        for t in timesteps:
            latents = torch.cat([clean[:k], latents[k:]])
            t_condition = torch.full((total,), int(t) // settings.condition_time_ratio, dtype=torch.long)
            noised = scheduler.add_noise(clean, _randn(tuple(clean.shape), generator, clean), t_condition.to(device))
            weight = condition_blend_weight(t_condition, settings).to(device=device, dtype=dtype)[:, None, None, None]
            condition = torch.cat([clean[:k], (weight * noised + (1.0 - weight) * latents)[k:]])
            model_input = torch.cat([latents, condition, mask_latents], dim=1)
            if unconditional:
                model_input = torch.cat([model_input, torch.cat([latents, uncond_condition, uncond_mask], dim=1)])
            timestep = torch.full((model_input.shape[0],), float(t), device=device, dtype=dtype)
            prediction = unet(model_input, timestep, batch_context, num_frames=total)
            if unconditional:
                cond, uncond = prediction.chunk(2)
                prediction = (1.0 + guidance_scale) * cond - guidance_scale * uncond
            latents = scheduler.step(prediction, int(t), latents, return_dict=False)[0]
    with models.running(models.vae) as vae:
        images = vae.decode(latents[k:] / scaling).sample
    return (images.float() / 2.0 + 0.5).clamp(0.0, 1.0)
