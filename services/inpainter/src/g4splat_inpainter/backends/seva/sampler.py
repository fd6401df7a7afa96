"""SEVA's denoiser and sampler: discrete EDM denoiser over shifted DDPM sigmas, Euler steps,
multi-view classifier-free guidance.

The network predicts -noise in EDM form: denoised = x - sigma * net(x / sqrt(sigma^2 + 1), idx),
idx the index of the nearest of the 1000 training sigmas. The sigmas are the DDPM schedule's
sqrt((1 - abar) / abar) times e^{log_snr_shift}.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from g4splat_inpainter.backends.seva.config import SevaSampling


def training_sigmas(sampling: SevaSampling) -> torch.Tensor:
    """[train_timesteps] float32 sigmas, ascending (index 0 = least noise)."""
    betas = torch.linspace(
        sampling.beta_start**0.5, sampling.beta_end**0.5, sampling.train_timesteps, dtype=torch.float64
    ) ** 2
    abar = torch.cumprod(1.0 - betas, dim=0)
    sigmas = ((1 - abar) / abar) ** 0.5 * np.exp(sampling.log_snr_shift)
    return sigmas.float()


def sampling_sigmas(sampling: SevaSampling, steps: int) -> torch.Tensor:
    """[steps + 1] descending sigmas of a `steps`-step run, ending with 0.

    The steps are the training indices ``linspace(T-1, 0, steps, endpoint=False)`` truncated,
    as the reference picks them.
    """
    n = sampling.train_timesteps
    if not 1 <= steps <= n:
        raise ValueError(f"steps must be in 1..{n}, got {steps}")
    sigmas = training_sigmas(sampling)
    if steps < n:
        sigmas = sigmas[np.linspace(n - 1, 0, steps, endpoint=False).astype(int)[::-1].copy()]
    return torch.cat([sigmas.flip(0), sigmas.new_zeros(1)])


@dataclass(frozen=True)
class Conditioning:
    """One side (conditional or not) of a guided forward over T frames.

    Attributes:
        context: [T, 1, D] image embedding per frame.
        concat: [T, 7, h, w] input-frame mask then Plücker rays, concatenated to the latent.
        rays: [T, 6, h, w] Plücker rays modulating the residual blocks.
        replace: [T, C, h, w] clean latents of the input frames (zeros elsewhere).
        replace_mask: [T, 1, 1, 1] 1 where `replace` overrides the noisy latent.
    """

    context: torch.Tensor
    concat: torch.Tensor
    rays: torch.Tensor
    replace: torch.Tensor
    replace_mask: torch.Tensor


Network = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
"""(x [N, C_in, h, w], idx [N], context [N, 1, D], rays [N, 6, h, w]) -> [N, C, h, w]."""


class DiscreteDenoiser:
    """The denoiser around the network (c_skip = 1, c_out = -sigma, c_in = 1 / sqrt(sigma^2 + 1))."""

    def __init__(self, sampling: SevaSampling, device: torch.device | str = "cpu") -> None:
        self.sigmas = training_sigmas(sampling).to(device)

    def index(self, sigma: torch.Tensor) -> torch.Tensor:
        """[N] indices of the training sigmas nearest to `sigma` [N]."""
        return (sigma[None] - self.sigmas[:, None]).abs().argmin(dim=0)

    def __call__(self, network: Network, x: torch.Tensor, sigma: torch.Tensor, cond: Conditioning) -> torch.Tensor:
        """denoised [N, C, h, w] of x [N, C, h, w] at noise levels sigma [N]."""
        idx = self.index(sigma)
        sigma = self.sigmas[idx][:, None, None, None]
        x = x * (1 - cond.replace_mask) + cond.replace * cond.replace_mask
        c_in = 1 / (sigma**2 + 1) ** 0.5
        net_in = torch.cat([(x * c_in).to(cond.concat.dtype), cond.concat], dim=1)
        out = network(net_in, idx, cond.context, cond.rays).to(x.dtype)
        return x - sigma * out


def _rotation_degrees(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """[N, M] angle between the rotations of a [N, 4, 4] and b [M, 4, 4]."""
    trace = (a[:, None, :3, :3] @ b[None, :, :3, :3].transpose(-1, -2)).diagonal(dim1=-2, dim2=-1).sum(-1)
    return torch.rad2deg(torch.acos(((trace - 1) / 2).clamp(-1, 1)))


def multiview_scales(
    scale: float, cfg_min: float, c2w: torch.Tensor, K: torch.Tensor, input_mask: torch.Tensor
) -> torch.Tensor:
    """[T] guidance scale per frame: `cfg_min` for frames that coincide with an input frame
    (rotation within 10 degrees, same position and intrinsics), `scale` elsewhere.

    Args:
        c2w: [T, 4, 4] normalised cameras; K: [T, 3, 3]; input_mask: [T] bool.
    """
    inputs = c2w[input_mask]
    rotation = _rotation_degrees(c2w, inputs).min(dim=-1).values
    translation = torch.linalg.norm(c2w[:, None, :3, 3] - inputs[None, :, :3, 3], dim=-1).min(dim=-1).values
    same_K = (K[:, None] == K[input_mask][None]).flatten(-2).all(-1).any(-1)
    close = (rotation < 10.0) & (translation < 1e-5) & same_K
    return torch.where(close, torch.full_like(rotation, cfg_min), torch.full_like(rotation, scale))


def euler_sample(
    network: Network,
    denoiser: DiscreteDenoiser,
    noise: torch.Tensor,
    cond: Conditioning,
    uncond: Conditioning,
    sigmas: torch.Tensor,
    scales: torch.Tensor,
    generator: torch.Generator | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> torch.Tensor:
    """Euler steps of the probability-flow ODE with multi-view CFG.

    Each step runs the unconditional and conditional sides in one batch and guides with
    ``uncond + scale * (cond - uncond)``, `scale` per frame. As the reference, each step first
    adds the noise that raises sigma by 1e-6 (s_churn = 0), drawn from `generator` on its
    device (the CPU's, so a seed gives the same noise everywhere) and moved to the latents'.

    Args:
        noise: [T, C, h, w] standard normal; scaled by sqrt(1 + sigma_0^2) here.
        sigmas: [S + 1] descending, from `sampling_sigmas`.
        scales: [T] from `multiview_scales`.
    Returns:
        [T, C, h, w] the denoised latents.
    """
    both = Conditioning(
        *(torch.cat([getattr(uncond, f), getattr(cond, f)]) for f in Conditioning.__dataclass_fields__)
    )
    x = noise * torch.sqrt(1.0 + sigmas[0] ** 2)
    scale = scales[:, None, None, None].to(x.dtype)
    steps = len(sigmas) - 1
    for i in range(steps):
        sigma = sigmas[i]
        sigma_hat = sigma + 1e-6
        eps = torch.randn(x.shape, generator=generator, device=generator.device if generator else "cpu").to(x)
        x = x + eps * (sigma_hat**2 - sigma**2) ** 0.5
        s = sigma_hat.expand(2 * x.shape[0]).to(x.device)
        denoised_u, denoised_c = denoiser(network, torch.cat([x, x]), s, both).chunk(2)
        denoised = denoised_u + scale * (denoised_c - denoised_u)
        x = x + (sigmas[i + 1] - sigma_hat) * (x - denoised) / sigma_hat
        if on_step is not None:
            on_step(i + 1, steps)
    return x
