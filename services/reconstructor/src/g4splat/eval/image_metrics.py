"""PSNR and SSIM of a rendered image against its photo, as the 3DGS / 2DGS metric scripts do.

Matched to `utils/image_utils.psnr` and `utils/loss_utils.ssim` of 3DGS (which 2DGS, MAtCha and
G4Splat reuse): images are RGB floats in [0, 1]; PSNR uses the MSE over all pixels and
channels; SSIM convolves each channel with a normalised 11x11 Gaussian window (sigma 1.5) with
zero padding ("same" size), uses C1 = 0.01^2, C2 = 0.03^2 and population (biased) variances,
and averages the map over every pixel and channel, borders included. Away from the borders the
map equals scikit-image's `structural_similarity(gaussian_weights=True, sigma=1.5,
use_sample_covariance=False, data_range=1)`, which pads by reflection and crops the border
before averaging instead.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import correlate1d

_C1 = 0.01**2
_C2 = 0.03**2


def _as_image(image: np.ndarray, name: str) -> np.ndarray:
    image = np.asarray(image, dtype=np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name} must be [H, W, 3], got {image.shape}")
    return image


def _check_pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred, gt = _as_image(pred, "pred"), _as_image(gt, "gt")
    if pred.shape != gt.shape:
        raise ValueError(f"image sizes differ: pred {pred.shape}, gt {gt.shape}")
    return pred, gt


def to_unit_float(image: np.ndarray) -> np.ndarray:
    """[H, W, C] uint8 in 0..255 -> [H, W, C] float64 in [0, 1] (floats pass through)."""
    image = np.asarray(image)
    if image.dtype == np.uint8:
        return image.astype(np.float64) / 255.0
    return image.astype(np.float64)


def psnr(pred: np.ndarray, gt: np.ndarray) -> float:
    """Peak signal-to-noise ratio in dB for a peak of 1.

    Args:
        pred, gt: [H, W, 3] RGB in [0, 1].
    Returns:
        10 log10(1 / MSE); +inf for identical images.
    """
    pred, gt = _check_pair(pred, gt)
    mse = float(((pred - gt) ** 2).mean())
    return math.inf if mse == 0.0 else -10.0 * math.log10(mse)


def gaussian_window(size: int = 11, sigma: float = 1.5) -> np.ndarray:
    """[size] normalised 1-D Gaussian taps centred on size // 2 (the 2-D window is separable)."""
    if size < 1 or sigma <= 0:
        raise ValueError(f"need size >= 1 and sigma > 0, got {size}, {sigma}")
    x = np.arange(size, dtype=np.float64) - size // 2
    taps = np.exp(-(x**2) / (2.0 * sigma**2))
    return taps / taps.sum()


def _blur(channels: np.ndarray, taps: np.ndarray) -> np.ndarray:
    out = correlate1d(channels, taps, axis=0, mode="constant", cval=0.0)
    return correlate1d(out, taps, axis=1, mode="constant", cval=0.0)


def ssim_map(pred: np.ndarray, gt: np.ndarray, window: int = 11, sigma: float = 1.5) -> np.ndarray:
    """Per-pixel, per-channel SSIM with a Gaussian window and zero padding.

    Args:
        pred, gt: [H, W, 3] RGB in [0, 1].
        window: window side in pixels (default 11).
        sigma: window standard deviation in pixels (default 1.5).
    Returns:
        [H, W, 3] SSIM values in [-1, 1].
    """
    pred, gt = _check_pair(pred, gt)
    taps = gaussian_window(window, sigma)
    mu_p, mu_g = _blur(pred, taps), _blur(gt, taps)
    var_p = _blur(pred * pred, taps) - mu_p**2
    var_g = _blur(gt * gt, taps) - mu_g**2
    cov = _blur(pred * gt, taps) - mu_p * mu_g
    numerator = (2.0 * mu_p * mu_g + _C1) * (2.0 * cov + _C2)
    denominator = (mu_p**2 + mu_g**2 + _C1) * (var_p + var_g + _C2)
    return numerator / denominator


def ssim(pred: np.ndarray, gt: np.ndarray, window: int = 11, sigma: float = 1.5) -> float:
    """Mean SSIM over all pixels and channels (3DGS `ssim` with size_average=True)."""
    return float(ssim_map(pred, gt, window, sigma).mean())
