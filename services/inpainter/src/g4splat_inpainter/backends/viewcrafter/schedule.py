"""The noise schedule and the DDIM sampler of ViewCrafter.

Training schedule: "scaled linear" betas (0.00085 -> 0.012 over 1000 steps) rescaled to zero
terminal SNR (Lin et al., WACV 2024, Algorithm 1), v-prediction, and DynamiCrafter's dynamic
latent rescale (latents scaled from 1 down to `base_scale` over the first `turning_step` steps).
Sampling: DDIM (Song et al., ICLR 2021) on "trailing" timesteps (the first step at t = 999),
classifier-free guidance in the `uncond + g (cond - uncond)` form, rescaled by the ratio of the
standard deviations (Lin et al., sec. 3.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from g4splat_inpainter.backends.viewcrafter.config import ScheduleConfig

# The buffers the reference's `DDPM.register_schedule` stores in the checkpoint, in its order.
SCHEDULE_BUFFERS = (
    "betas",
    "alphas_cumprod",
    "alphas_cumprod_prev",
    "sqrt_alphas_cumprod",
    "sqrt_one_minus_alphas_cumprod",
    "log_one_minus_alphas_cumprod",
    "sqrt_recip_alphas_cumprod",
    "sqrt_recipm1_alphas_cumprod",
    "posterior_variance",
    "posterior_log_variance_clipped",
    "posterior_mean_coef1",
    "posterior_mean_coef2",
    "scale_arr",
)


def zero_terminal_snr(betas: np.ndarray) -> np.ndarray:
    """Betas whose cumulative alpha reaches exactly 0 at the last step, keeping the first."""
    root = np.sqrt(np.cumprod(1.0 - betas))
    first, last = root[0], root[-1]
    root = (root - last) * first / (first - last)
    alphas_cumprod = root**2
    alphas = np.concatenate([alphas_cumprod[:1], alphas_cumprod[1:] / alphas_cumprod[:-1]])
    return 1.0 - alphas


def schedule_buffers(config: ScheduleConfig) -> dict[str, torch.Tensor]:
    """The schedule tensors of a v-prediction model, float32, as the checkpoint stores them:
    [timesteps] each, and `scale_arr` [turning_step + timesteps]."""
    betas = np.linspace(config.linear_start**0.5, config.linear_end**0.5, config.timesteps, dtype=np.float64) ** 2
    if config.zero_terminal_snr:
        betas = zero_terminal_snr(betas)
    alphas_cumprod = np.cumprod(1.0 - betas)
    prev = np.append(1.0, alphas_cumprod[:-1])
    with np.errstate(divide="ignore"):
        posterior_variance = betas * (1.0 - prev) / (1.0 - alphas_cumprod)
        values = {
            "betas": betas,
            "alphas_cumprod": alphas_cumprod,
            "alphas_cumprod_prev": prev,
            "sqrt_alphas_cumprod": np.sqrt(alphas_cumprod),
            "sqrt_one_minus_alphas_cumprod": np.sqrt(1.0 - alphas_cumprod),
            "log_one_minus_alphas_cumprod": np.log(1.0 - alphas_cumprod),
            # A v-prediction model stores zeros here (the reference never uses them).
            "sqrt_recip_alphas_cumprod": np.zeros_like(betas),
            "sqrt_recipm1_alphas_cumprod": np.zeros_like(betas),
            "posterior_variance": posterior_variance,
            "posterior_log_variance_clipped": np.log(np.maximum(posterior_variance, 1e-20)),
            "posterior_mean_coef1": betas * np.sqrt(prev) / (1.0 - alphas_cumprod),
            "posterior_mean_coef2": (1.0 - prev) * np.sqrt(1.0 - betas) / (1.0 - alphas_cumprod),
            "scale_arr": np.concatenate(
                [np.linspace(1.0, config.base_scale, config.turning_step), np.full(config.timesteps, config.base_scale)]
            ),
        }
    return {name: torch.tensor(values[name], dtype=torch.float32) for name in SCHEDULE_BUFFERS}


def trailing_timesteps(steps: int, timesteps: int = 1000) -> np.ndarray:
    """[steps] ascending int64 DDIM timesteps ending at `timesteps - 1` (the reference's
    'uniform_trailing')."""
    if not 1 <= steps <= timesteps:
        raise ValueError(f"DDIM steps must be in 1..{timesteps}, got {steps}")
    stride = timesteps / steps
    return np.flip(np.round(np.arange(timesteps, 0, -stride))).astype(np.int64) - 1


@dataclass(frozen=True)
class DDIMPlan:
    """Per-step constants of a DDIM run, indexed by step (0 = the least noisy), float32 as the
    reference computes its updates (its first trailing step's direction term is the float32
    residue of 1 - alpha_prev - sigma^2, which is 0 in exact arithmetic).

    Attributes:
        timesteps: [S] int64 model timesteps, ascending.
        alphas_prev: [S] cumulative alpha of the step each update lands on.
        sigmas: [S] noise added by each update (eta scales it).
        sqrt_alphas: [S], sqrt_one_minus_alphas: [S] at each step's timestep.
        rescale: [S] ratio of the dynamic latent scales between landing and current step.
    """

    timesteps: torch.Tensor
    alphas_prev: torch.Tensor
    sigmas: torch.Tensor
    sqrt_alphas: torch.Tensor
    sqrt_one_minus_alphas: torch.Tensor
    rescale: torch.Tensor

    @property
    def steps(self) -> int:
        return int(self.timesteps.shape[0])


def ddim_plan(buffers: dict[str, torch.Tensor], steps: int, eta: float) -> DDIMPlan:
    """The constants of `steps` trailing DDIM steps.

    Args:
        buffers: the schedule tensors (`schedule_buffers`, or a loaded model's buffers):
            `alphas_cumprod`, `sqrt_alphas_cumprod`, `sqrt_one_minus_alphas_cumprod` [T] and
            `scale_arr` [T'] (absent: no dynamic rescale).
        steps: DDIM steps.
        eta: 0 deterministic, 1 the release's default.
    """
    acp = buffers["alphas_cumprod"].float().cpu()
    ts = torch.from_numpy(trailing_timesteps(steps, acp.shape[0]).copy())
    alphas = acp[ts]
    alphas_prev = torch.cat([acp[:1], acp[ts[:-1]]])
    a, prev = alphas.double(), alphas_prev.double()
    sigmas = (eta * torch.sqrt((1 - prev) / (1 - a) * (1 - a / prev))).float()
    scale_arr = buffers.get("scale_arr")
    if scale_arr is None:
        rescale = torch.ones_like(alphas)
    else:
        scales = scale_arr.float().cpu()
        rescale = torch.cat([scales[:1], scales[ts][:-1]]) / scales[ts]
    return DDIMPlan(
        timesteps=ts,
        alphas_prev=alphas_prev,
        sigmas=sigmas,
        sqrt_alphas=buffers["sqrt_alphas_cumprod"].float().cpu()[ts],
        sqrt_one_minus_alphas=buffers["sqrt_one_minus_alphas_cumprod"].float().cpu()[ts],
        rescale=rescale,
    )


def guided_v(v_cond: torch.Tensor, v_uncond: torch.Tensor, scale: float, rescale: float) -> torch.Tensor:
    """Classifier-free guidance with guidance rescale.

    Args:
        v_cond, v_uncond: [B, ...] predictions with and without the text and image condition.
        scale: guidance scale g: `uncond + g (cond - uncond)`.
        rescale: phi in [0, 1]: blend of the guided prediction and that prediction rescaled
            to the per-sample standard deviation of `v_cond`.
    Returns:
        [B, ...].
    """
    guided = v_uncond + scale * (v_cond - v_uncond)
    if rescale <= 0:
        return guided
    dims = list(range(1, v_cond.ndim))
    ratio = v_cond.std(dim=dims, keepdim=True) / guided.std(dim=dims, keepdim=True)
    return rescale * guided * ratio + (1 - rescale) * guided


def ddim_step(x: torch.Tensor, v: torch.Tensor, plan: DDIMPlan, index: int, noise: torch.Tensor | None) -> torch.Tensor:
    """One DDIM update from step `index` with a v-prediction.

    Args:
        x: [B, ...] float32 latents at `plan.timesteps[index]`.
        v: [B, ...] float32 (guided) v-prediction.
        index: the step, counting from the least noisy.
        noise: [B, ...] standard normal noise (needed when the step's sigma is not 0).
    Returns:
        [B, ...] latents at the previous step.
    """
    at = lambda values: values[index].to(x.device)  # noqa: E731
    a, b = at(plan.sqrt_alphas), at(plan.sqrt_one_minus_alphas)
    eps = a * v + b * x
    pred_x0 = (a * x - b * v) * at(plan.rescale)
    alpha_prev, sigma = at(plan.alphas_prev), at(plan.sigmas)
    # Clamped: rounding must never make the first trailing step's direction term NaN.
    direction = (1.0 - alpha_prev - sigma**2).clamp(min=0).sqrt() * eps
    out = alpha_prev.sqrt() * pred_x0 + direction
    if float(sigma) > 0:
        if noise is None:
            raise ValueError("a stochastic DDIM step (eta > 0) needs noise")
        out = out + sigma * noise.to(out)
    return out
