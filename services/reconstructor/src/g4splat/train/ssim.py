"""Structural similarity with a Gaussian window (Wang et al. 2004), as 3DGS/2DGS train with."""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F

SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
"""Stabilising constants for images in [0, 1] (K1 = 0.01, K2 = 0.03, L = 1)."""


def gaussian_kernel_1d(size: int, sigma: float, *, dtype: torch.dtype = torch.float32) -> Tensor:
    """[size] normalised 1-D Gaussian centred on the middle tap."""
    coords = torch.arange(size, dtype=dtype) - (size - 1) / 2.0
    g = torch.exp(-(coords**2) / (2.0 * sigma**2))
    return g / g.sum()


def gaussian_window(size: int, sigma: float, *, dtype: torch.dtype = torch.float32) -> Tensor:
    """[size, size] normalised 2-D Gaussian kernel (the outer product of two 1-D ones)."""
    g = gaussian_kernel_1d(size, sigma, dtype=dtype)
    return g[:, None] * g[None, :]


def gaussian_blur(images: Tensor, size: int, sigma: float) -> Tensor:
    """Zero-padded 'same' Gaussian blur of each channel.

    Two 1-D passes, equal to one 2-D convolution with `gaussian_window` and zero padding
    (the 3DGS SSIM), at 2 x size instead of size^2 taps per pixel.

    Args:
        images: [B, C, H, W].
    Returns:
        [B, C, H, W].
    """
    channels = images.shape[1]
    g = gaussian_kernel_1d(size, sigma, dtype=images.dtype).to(images.device)
    rows = F.conv2d(images, g.view(1, 1, 1, size).expand(channels, 1, 1, size), padding=(0, size // 2), groups=channels)
    return F.conv2d(rows, g.view(1, 1, size, 1).expand(channels, 1, size, 1), padding=(size // 2, 0), groups=channels)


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
    x = a.permute(2, 0, 1)
    y = b.permute(2, 0, 1)
    # One blur call for the five moments.
    moments = gaussian_blur(torch.cat([x, y, x * x, y * y, x * y])[None], window, sigma)[0]
    mu_x, mu_y, xx, yy, xy = moments.chunk(5)
    var_x = xx - mu_x**2
    var_y = yy - mu_y**2
    cov = xy - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * cov + SSIM_C2)
    den = (mu_x**2 + mu_y**2 + SSIM_C1) * (var_x + var_y + SSIM_C2)
    return (num / den).permute(1, 2, 0)


def ssim(a: Tensor, b: Tensor, *, window: int = 11, sigma: float = 1.5) -> Tensor:
    """Mean SSIM of two [H, W, C] images in [0, 1]: a scalar, 1 for identical images."""
    return ssim_map(a, b, window=window, sigma=sigma).mean()
