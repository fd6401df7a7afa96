from __future__ import annotations

import numpy as np
import pytest

from g4splat.eval.depth_metrics import depth_metrics


def gt_depth(seed: int = 0, shape=(40, 50)) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.5, 6.0, shape)


@pytest.mark.parametrize("scale", [0.7, 0.95, 1.0, 1.1, 1.3])
def test_scaled_depth_has_abs_rel_of_scale_minus_one(scale):
    gt = gt_depth()
    result = depth_metrics(scale * gt, gt)
    assert result.abs_rel == pytest.approx(abs(scale - 1.0))
    assert result.rmse_m == pytest.approx(abs(scale - 1.0) * np.sqrt((gt**2).mean()))
    within = max(scale, 1 / scale) < 1.25
    assert result.delta_1_25_pct == (100.0 if within else 0.0)
    assert result.valid_fraction == 1.0


def test_unknown_pixels_are_left_out():
    gt = gt_depth(1)
    pred = 1.1 * gt
    gt[:10] = 0.0  # unknown ground truth
    pred[:, :5] = 0.0  # no prediction
    pred[-1, -1] = np.nan
    result = depth_metrics(pred, gt)
    valid = (gt > 0) & (pred > 0) & np.isfinite(pred)
    assert result.valid_pixels == int(valid.sum())
    assert result.abs_rel == pytest.approx(0.1)
    assert result.valid_fraction == pytest.approx(valid.mean())
    assert result.gt_coverage == pytest.approx(valid.sum() / (gt > 0).sum())


def test_no_valid_pixel_gives_none():
    assert depth_metrics(np.zeros((4, 4)), np.ones((4, 4))) is None


def test_mismatched_sizes_are_rejected():
    with pytest.raises(ValueError, match="equal size"):
        depth_metrics(np.ones((4, 4)), np.ones((4, 5)))
