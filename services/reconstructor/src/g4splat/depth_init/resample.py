"""Depth maps at another resolution, without inventing depth across holes or edges."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

_EPS = 1e-12


def nearest_resample(values: np.ndarray, width: int, height: int) -> np.ndarray:
    """A label-like map [h, w, ...] (masks, counts, source codes) at [height, width, ...]: each
    output pixel takes the input pixel under its centre."""
    rows = np.minimum((np.arange(height) + 0.5) * values.shape[0] / height, values.shape[0] - 1).astype(int)
    cols = np.minimum((np.arange(width) + 0.5) * values.shape[1] / width, values.shape[1] - 1).astype(int)
    return values[np.ix_(rows, cols)]


def longer_side_size(width: int, height: int, longer: int) -> tuple[int, int]:
    """(width, height) scaled so that the longer side is at most `longer`, aspect kept."""
    scale = min(1.0, longer / max(width, height))
    return max(1, round(width * scale)), max(1, round(height * scale))


def resample_depth(depth: Tensor, confidence: Tensor, width: int, height: int) -> tuple[Tensor, Tensor]:
    """Depth and confidence at [height, width], averaged in inverse depth over valid pixels.

    Downsampling averages each output pixel's footprint (area) over its valid pixels and keeps
    it when at least half the footprint is valid. Upsampling blends bilinearly and keeps an
    output pixel only when all the input pixels it blends are valid, so holes grow by at most
    one input pixel.

    Args:
        depth: [h, w] z-depth, NaN or <= 0 where unknown.
        confidence: [h, w].
        width, height: the output size.
    Returns:
        depth [height, width] (NaN where unknown), confidence [height, width] (0 there).
    """
    valid = torch.isfinite(depth) & (depth > 0)
    if tuple(depth.shape) == (height, width):
        return torch.where(valid, depth, torch.full_like(depth, float("nan"))), torch.where(
            valid, confidence, torch.zeros_like(confidence)
        )
    inverse = torch.where(valid, 1.0 / torch.where(valid, depth, torch.ones_like(depth)), torch.zeros_like(depth))
    weight = valid.to(inverse.dtype)
    stack = torch.stack([inverse * weight, weight, confidence.to(inverse.dtype) * weight])[None]
    downsampling = height * width < depth.shape[0] * depth.shape[1]
    if downsampling:
        out = F.interpolate(stack, size=(height, width), mode="area")[0]
        ok = out[1] >= 0.5
    else:
        out = F.interpolate(stack, size=(height, width), mode="bilinear", align_corners=False)[0]
        ok = out[1] > 0.999
    coverage = out[1].clamp(min=_EPS)
    out_depth = torch.where(ok, coverage / out[0].clamp(min=_EPS), torch.full_like(out[0], float("nan")))
    out_conf = torch.where(ok, out[2] / coverage, torch.zeros_like(out[2]))
    return out_depth, out_conf
