"""The whole ViewCrafter checkpoint as one module tree, and the clip sampler.

Top-level names are the reference's `VIPLatentDiffusion` attributes: `model.diffusion_model`
(the UNet), `first_stage_model` (the VAE), `cond_stage_model` (text), `embedder` (image),
`image_proj_model` (resampler), and the schedule buffers. The Lightning checkpoint's
`state_dict` loads into it strictly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import torch
from torch import nn

from g4splat_inpainter.backends.viewcrafter.autoencoder import AutoencoderKL
from g4splat_inpainter.backends.viewcrafter.clip import ImageEncoder, TextEncoder
from g4splat_inpainter.backends.viewcrafter.config import ViewCrafterConfig
from g4splat_inpainter.backends.viewcrafter.resampler import Resampler
from g4splat_inpainter.backends.viewcrafter.schedule import ddim_plan, ddim_step, guided_v, schedule_buffers
from g4splat_inpainter.backends.viewcrafter.unet import VideoUNet

NETWORKS = ("model", "first_stage_model", "cond_stage_model", "embedder", "image_proj_model")


class DiffusionWrapper(nn.Module):
    """Holds the UNet under `model.diffusion_model`, as the checkpoint names it."""

    def __init__(self, unet: VideoUNet) -> None:
        super().__init__()
        self.diffusion_model = unet


class ViewCrafterModel(nn.Module):
    def __init__(self, config: ViewCrafterConfig) -> None:
        super().__init__()
        self.config = config
        self.model = DiffusionWrapper(VideoUNet(config.unet))
        self.first_stage_model = AutoencoderKL(config.autoencoder)
        self.cond_stage_model = TextEncoder(config.text)
        self.embedder = ImageEncoder(config.text, config.vision)
        self.image_proj_model = Resampler(config.resampler)
        for name, value in schedule_buffers(config.schedule).items():
            self.register_buffer(name, value)
        self.execution_device = torch.device("cpu")
        self.offload = False

    @property
    def unet(self) -> VideoUNet:
        return self.model.diffusion_model

    def to_runtime(self, device: torch.device | str, dtype: torch.dtype, offload: bool = False) -> ViewCrafterModel:
        """Run on `device`: the networks take `dtype`, the schedule buffers stay float32. With
        `offload` the networks wait on the CPU and each visits `device` only while it runs."""
        self.execution_device = torch.device(device)
        self.offload = offload
        self.to("cpu" if offload else device)
        for name in NETWORKS:
            getattr(self, name).to(dtype)
        return self

    @contextmanager
    def running(self, *modules: nn.Module) -> Iterator[None]:
        """`modules` on the execution device for the block (back on the CPU after, with offload)."""
        if self.offload:
            for module in modules:
                module.to(self.execution_device)
        try:
            yield
        finally:
            if self.offload:
                for module in modules:
                    module.to("cpu")

    def image_context(self, frames: torch.Tensor) -> torch.Tensor:
        """[B, 3, H, W] in [-1, 1] -> [B, Q, context_dim] resampled CLIP image tokens."""
        return self.image_proj_model(self.embedder(frames))

    @torch.no_grad()
    def sample(
        self,
        video: torch.Tensor,
        text: torch.Tensor,
        uncond_text: torch.Tensor,
        steps: int,
        guidance_scale: float,
        generator: torch.Generator,
        progress: Callable[[int, int], None] | None = None,
    ) -> torch.Tensor:
        """Denoise one clip conditioned on its renders (the reference's `image_guided_synthesis`).

        Args:
            video: [B, 3, T, H, W] in [-1, 1]: frame 0 a photo, the others renders with their
                holes black.
            text, uncond_text: [B, 77, context_dim] contexts of the prompt and of "".
            steps: DDIM steps.
            guidance_scale: 1 runs the conditional model only.
            generator: CPU generator for every random draw (posterior samples, initial
                noise, DDIM noise), so a seed gives the same result on any device.
            progress: called with (step done, steps).
        Returns:
            [B, 3, T, H, W] generated frames in [-1, 1].
        """
        config = self.config
        b, _, t, h, w = video.shape
        device = self.execution_device
        dtype = self.unet.time_embed[0].weight.dtype
        f = config.latent_factor
        latent_shape = (b * t, config.autoencoder.embed_dim, h // f, w // f)
        frames = video.transpose(1, 2).reshape(b * t, 3, h, w).to(device, dtype)
        with self.running(self.first_stage_model):
            cond_latents = self.first_stage_model.encode(frames, generator)
        cond_latents = cond_latents.reshape(b, t, *latent_shape[1:]).transpose(1, 2)

        first = video[:, :, 0].to(device, dtype)
        with self.running(self.embedder, self.image_proj_model):
            image, black = self.image_context(first), self.image_context(torch.zeros_like(first))
        context = torch.cat([text.to(device, dtype), image], dim=1)
        uncond = torch.cat([uncond_text.to(device, dtype), black], dim=1)
        fs = torch.full((b,), config.sampling.frame_stride, dtype=torch.long, device=device)

        plan = ddim_plan(dict(self.named_buffers(recurse=False)), steps, config.sampling.eta)
        shape = cond_latents.shape
        x = torch.randn(shape, generator=generator).to(device, torch.float32)
        with self.running(self.unet):
            for done, index in enumerate(reversed(range(plan.steps))):
                timestep = torch.full((b,), int(plan.timesteps[index]), dtype=torch.long, device=device)
                inputs = torch.cat([x.to(dtype), cond_latents], dim=1)
                v = self.unet(inputs, timestep, context, fs).float()
                if guidance_scale != 1.0:
                    v_uncond = self.unet(inputs, timestep, uncond, fs).float()
                    v = guided_v(v, v_uncond, guidance_scale, config.sampling.guidance_rescale)
                noise = torch.randn(shape, generator=generator) if plan.sigmas[index] > 0 else None
                x = ddim_step(x, v, plan, index, noise)
                if progress is not None:
                    progress(done + 1, plan.steps)

        latents = x.to(dtype).transpose(1, 2).reshape(latent_shape)
        with self.running(self.first_stage_model):
            decoded = self.first_stage_model.decode(latents).float().clamp(-1.0, 1.0)
        return decoded.reshape(b, t, 3, h, w).transpose(1, 2)


def init_random(model: nn.Module, seed: int) -> None:
    """Fill every parameter with seeded random values of a trained network's scale.

    Matrices and kernels get N(0, 1/fan_in); norm weights 1 + N(0, 0.1); biases and vectors
    N(0, 0.02); the CLIP logit scale log(1/0.07). Buffers keep their computed values.
    """
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, param in model.named_parameters():
            shape = param.shape
            if param.ndim == 0:
                values = torch.full(shape, math.log(1 / 0.07))
            elif param.ndim >= 2:
                fan_in = math.prod(shape[1:]) if "embedding" not in name else shape[-1]
                values = torch.randn(shape, generator=generator) / math.sqrt(fan_in)
            elif name.endswith("weight"):
                values = 1.0 + 0.1 * torch.randn(shape, generator=generator)
            else:
                values = 0.02 * torch.randn(shape, generator=generator)
            param.copy_(values.to(param.dtype))
