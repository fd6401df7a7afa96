"""One SEVA forward over T frames: encode the inputs, condition, sample, decode.

The VAE is diffusers' `AutoencoderKL` (SD-2.1's, latents scaled by its `scaling_factor`); the
image encoder is transformers' `CLIPVisionModelWithProjection` (OpenCLIP ViT-H/14's weights):
its projected embedding of each input frame, averaged over the inputs, is every frame's
cross-attention context, as the reference's `encode_image` gives it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from g4splat_inpainter.backends.quiet import quiet_loading
from g4splat_inpainter.backends.seva.cameras import camera_conditioning
from g4splat_inpainter.backends.seva.config import SevaSampling
from g4splat_inpainter.backends.seva.sampler import (
    Conditioning,
    DiscreteDenoiser,
    euler_sample,
    multiview_scales,
    sampling_sigmas,
)
from g4splat_inpainter.backends.seva.unet import SevaUNet
from g4splat_inpainter.runtime import RuntimeOptions

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
CLIP_SIZE = 224


@dataclass(frozen=True)
class ForwardFrames:
    """The T frames of one forward.

    Attributes:
        images: [T, 3, H, W] in [-1, 1]; only the input frames' are read.
        input_mask: [T] bool, True for frames whose image conditions the forward.
        c2w: [T, 4, 4] OpenCV camera-to-world.
        K_normalised: [T, 3, 3] intrinsics divided by the image size.
        all_c2w: [N, 4, 4] every camera of the request (the normalisation's centre).
    """

    images: torch.Tensor
    input_mask: torch.Tensor
    c2w: torch.Tensor
    K_normalised: torch.Tensor
    all_c2w: torch.Tensor


class SevaModels:
    """The three networks, on the device (or on the CPU, moved in per use, with `cpu_offload`)."""

    def __init__(self, unet: SevaUNet, vae: nn.Module, image_encoder: nn.Module, runtime: RuntimeOptions) -> None:
        self.runtime = runtime
        self.device = torch.device(runtime.device)
        self.dtype = runtime.torch_dtype()
        home = torch.device("cpu") if runtime.cpu_offload else self.device
        self.unet = unet.to(home, self.dtype).eval().requires_grad_(False)
        with quiet_loading():  # diffusers warns about casting a VAE that has no float32-only parts
            self.vae = vae.to(home, self.dtype).eval().requires_grad_(False)
        self.image_encoder = image_encoder.to(home, self.dtype).eval().requires_grad_(False)
        if runtime.vae_tiling:
            self.vae.enable_tiling()
        self.latent_factor = 2 ** (len(vae.config.block_out_channels) - 1)
        self.latent_channels = int(vae.config.latent_channels)
        self.scaling_factor = float(vae.config.scaling_factor)

    @contextlib.contextmanager
    def on_device(self, module: nn.Module) -> Iterator[nn.Module]:
        if not self.runtime.cpu_offload:
            yield module
            return
        module.to(self.device)
        try:
            yield module
        finally:
            module.to("cpu")
            if self.device.type == "cuda":
                torch.cuda.empty_cache()

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """[n, 3, H, W] in [-1, 1] -> [n, C, H/f, W/f] scaled latents (means, no sampling)."""
        with self.on_device(self.vae) as vae:
            chunks = images.split(1 if self.runtime.vae_slicing else len(images))
            z = [vae.encode(c.to(self.device, self.dtype)).latent_dist.mean for c in chunks]
        return torch.cat(z) * self.scaling_factor

    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """[n, C, h, w] -> [n, 3, h*f, w*f] in [-1, 1] (float32)."""
        with self.on_device(self.vae) as vae:
            chunks = (latents / self.scaling_factor).split(1 if self.runtime.vae_slicing else len(latents))
            images = [vae.decode(c.to(self.device, self.dtype)).sample.float() for c in chunks]
        return torch.cat(images).clamp(-1, 1)

    def embed(self, images: torch.Tensor) -> torch.Tensor:
        """[n, 3, H, W] in [-1, 1] -> [D], the mean projected CLIP embedding."""
        x = F.interpolate(images.float(), size=(CLIP_SIZE, CLIP_SIZE), mode="bicubic", antialias=True)
        x = ((x + 1) / 2 - torch.tensor(CLIP_MEAN)[:, None, None]) / torch.tensor(CLIP_STD)[:, None, None]
        with self.on_device(self.image_encoder) as encoder:
            embeds = encoder(pixel_values=x.to(self.device, self.dtype)).image_embeds
        return embeds.float().mean(dim=0)


@torch.inference_mode()
def sample_forward(
    models: SevaModels,
    frames: ForwardFrames,
    sampling: SevaSampling,
    steps: int,
    cfg: float,
    generator: torch.Generator,
    on_step: Callable[[int, int], None] | None = None,
) -> torch.Tensor:
    """Generate the frames of one forward.

    Returns:
        [T, 3, H, W] in [-1, 1], float32 on the CPU (input frames are regenerated too; callers
        keep only the outputs).
    """
    device, dtype = models.device, models.dtype
    T, _, H, W = frames.images.shape
    f = models.latent_factor
    h, w = H // f, W // f
    mask = frames.input_mask.to(device)
    inputs = frames.images[frames.input_mask]
    latents = models.encode(inputs).float()
    embedding = models.embed(inputs).to(dtype)
    cams = camera_conditioning(
        frames.c2w.to(device), frames.K_normalised.to(device), frames.all_c2w.to(device), sampling.camera_scale, h, w
    )
    rays = cams.rays.to(dtype)
    replace = latents.new_zeros(T, models.latent_channels, h, w)
    replace[mask] = latents
    mask_map = mask.to(dtype)[:, None, None, None].expand(T, 1, h, w)
    cond = Conditioning(
        context=embedding.expand(T, 1, -1),
        concat=torch.cat([mask_map, rays], dim=1),
        rays=rays,
        replace=replace,
        replace_mask=mask.float()[:, None, None, None],
    )
    uncond = Conditioning(
        context=torch.zeros_like(cond.context),
        concat=torch.cat([torch.zeros_like(mask_map), rays], dim=1),
        rays=rays,
        replace=torch.zeros_like(replace),
        replace_mask=torch.zeros_like(cond.replace_mask),
    )
    scales = multiview_scales(cfg, sampling.cfg_min, cams.c2w, frames.K_normalised.to(device), mask)
    denoiser = DiscreteDenoiser(sampling, device)
    noise = torch.randn((T, models.latent_channels, h, w), generator=generator, device=generator.device)
    with models.on_device(models.unet) as unet:

        def network(x: torch.Tensor, idx: torch.Tensor, context: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
            return unet(x, idx, context, rays, num_frames=T)

        z = euler_sample(
            network,
            denoiser,
            noise.to(device),
            cond,
            uncond,
            sampling_sigmas(sampling, steps).to(device),
            scales,
            generator=generator,
            on_step=on_step,
        )
    return models.decode(z).cpu()
