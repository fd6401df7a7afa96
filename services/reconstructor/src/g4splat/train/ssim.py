"""Structural similarity with a Gaussian window (Wang et al. 2004), as 3DGS/2DGS train with."""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F

SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
"""Stabilising constants for images in [0, 1] (K1 = 0.01, K2 = 0.03, L = 1)."""


def gaussian_window(size: int, sigma: float, *, dtype: torch.dtype = torch.float32) -> Tensor:
    """[size, size] normalised 2-D Gaussian kernel centred on the middle pixel."""
    coords = torch.arange(size, dtype=dtype) - (size - 1) / 2.0
    g = torch.exp(-(coords**2) / (2.0 * sigma**2))
    g = g / g.sum()
    return g[:, None] * g[None, :]


def ssim_map(a: Tensor, b: Tensor, *, window: int = 11, sigma: float = 1.5) -> Tensor:
    """Per-pixel SSIM of two images.

    Args:
        a, b: [H, W, C] images with values in [0, 1].
        window: Gaussian window size in pixels (default 11).
        sigma: window standard deviation in pixels (default 1.5).
    Returns:
        [H, W, C] SSIM; the window is zero-padded at the borders, as in the 3DGS code.
    """
    if a.shape != b.shape or a.ndim != 3:
        raise ValueError(f"images must both be [H, W, C], got {list(a.shape)} and {list(b.shape)}")
    channels = a.shape[-1]
    kernel = gaussian_window(window, sigma, dtype=a.dtype).to(a.device)
    kernel = kernel.expand(channels, 1, window, window).contiguous()
    x = a.permute(2, 0, 1)[None]
    y = b.permute(2, 0, 1)[None]

    def blur(t: Tensor) -> Tensor:
        return F.conv2d(t, kernel, padding=window // 2, groups=channels)

    mu_x, mu_y = blur(x), blur(y)
    var_x = blur(x * x) - mu_x**2
    var_y = blur(y * y) - mu_y**2
    cov = blur(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * cov + SSIM_C2)
    den = (mu_x**2 + mu_y**2 + SSIM_C1) * (var_x + var_y + SSIM_C2)
    return (num / den)[0].permute(1, 2, 0)


def ssim(a: Tensor, b: Tensor, *, window: int = 11, sigma: float = 1.5) -> Tensor:
    """Mean SSIM of two [H, W, C] images in [0, 1]: a scalar, 1 for identical images."""
    return ssim_map(a, b, window=window, sigma=sigma).mean()
