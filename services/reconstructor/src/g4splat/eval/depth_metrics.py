"""Depth error of a rendered z-depth map against ground-truth depth.

The usual monocular-depth definitions (Eigen et al. 2014), on the pixels where both depths are
known (finite and > 0; 0 marks unknown ground truth):
AbsRel = mean |pred - gt| / gt; RMSE = sqrt(mean (pred - gt)^2) in metres;
delta < 1.25 = fraction of pixels with max(pred / gt, gt / pred) < 1.25, in percent.
No scale alignment: the depths are compared in the scene's metric frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthMetrics:
    """Depth error on the valid pixels of one view.

    Attributes:
        abs_rel: mean absolute relative error (unitless).
        rmse_m: root mean square error, metres.
        delta_1_25_pct: percent of valid pixels within a factor 1.25.
        valid_fraction: valid pixels / all pixels.
        gt_coverage: valid pixels / pixels with known ground truth.
        valid_pixels: how many pixels were compared.
    """

    abs_rel: float
    rmse_m: float
    delta_1_25_pct: float
    valid_fraction: float
    gt_coverage: float
    valid_pixels: int


def valid_depth_mask(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """[H, W] bool: pixels where both depths are finite and positive."""
    return np.isfinite(pred) & np.isfinite(gt) & (pred > 0) & (gt > 0)


def depth_metrics(pred: np.ndarray, gt: np.ndarray) -> DepthMetrics | None:
    """AbsRel, RMSE and delta < 1.25 of `pred` against `gt`.

    Args:
        pred: [H, W] predicted z-depth, metres (0 or non-finite = no prediction).
        gt: [H, W] ground-truth z-depth, metres (0 = unknown).
    Returns:
        DepthMetrics, or None when no pixel is valid.
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.ndim != 2 or pred.shape != gt.shape:
        raise ValueError(f"depths must be [H, W] of equal size, got {pred.shape} and {gt.shape}")
    mask = valid_depth_mask(pred, gt)
    count = int(mask.sum())
    if count == 0:
        return None
    p, g = pred[mask], gt[mask]
    ratio = np.maximum(p / g, g / p)
    known = int((np.isfinite(gt) & (gt > 0)).sum())
    return DepthMetrics(
        abs_rel=float((np.abs(p - g) / g).mean()),
        rmse_m=float(np.sqrt(((p - g) ** 2).mean())),
        delta_1_25_pct=100.0 * float((ratio < 1.25).mean()),
        valid_fraction=count / mask.size,
        gt_coverage=count / known,
        valid_pixels=count,
    )
