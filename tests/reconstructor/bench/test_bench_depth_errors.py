from __future__ import annotations

import numpy as np
import pytest

from g4splat.bench._depth_sheet import (
    ERROR_CAP,
    SOURCE_COLOURS,
    SheetRow,
    depth_error_sheet,
    error_colours,
    relative_error,
    source_colours,
)
from g4splat.bench.depth import nearest_at_size, view_errors
from g4splat.planes.plane_depth import DepthSource

H, W = 48, 64


def _wall() -> np.ndarray:
    """A slanted wall: depth 2 m on the left to 3 m on the right."""
    return np.tile(np.linspace(2.0, 3.0, W, dtype=np.float32), (H, 1))


def test_errors_split_into_measured_and_filled_pixels():
    gt = _wall()
    measured = np.zeros((H, W), dtype=bool)
    measured[:, : W // 2] = True
    chart = np.where(measured, gt, 1.5 * gt)
    plane = gt.copy()
    plane[:4] = np.nan
    # The chart at half resolution: the bench resamples every map to the ground truth's size.
    half = chart.reshape(H // 2, 2, W // 2, 2).mean(axis=(1, 3))
    source = np.where(measured, DepthSource.PLANE, DepthSource.FILLED).astype(np.uint8)
    source[:, 3 * W // 4 :] = DepthSource.PLANE  # a plane reaches half the filled pixels
    errors = view_errors(
        gt, None, np.full((H, W), np.nan), half, measured=measured[::2, ::2], plane_aware=plane, source=source
    )
    assert errors["raw"] is None and errors["aligned"] is None
    assert errors["chart_measured"]["abs_rel"] < 0.02
    assert errors["chart_filled"]["abs_rel"] == pytest.approx(0.5, abs=0.03)
    assert errors["chart_measured"]["gt_coverage"] == pytest.approx(0.5, abs=0.05)
    assert errors["plane_aware_filled"]["abs_rel"] < 1e-5
    assert errors["plane_aware"]["gt_coverage"] == pytest.approx(1 - 4 / H, abs=1e-6)
    assert errors["chart"]["abs_rel"] == pytest.approx(0.25, abs=0.03)
    # What trains the pm rows: every pixel but the FILLED quarter (and the invalid rows).
    assert errors["plane_aware_supervised"]["gt_coverage"] == pytest.approx(0.75 * (1 - 4 / H), abs=0.02)


def test_supervising_depth_is_split_by_source():
    gt = _wall()
    plane = gt.copy()
    plane[:, W // 2 :] *= 1.2  # the layout half is 20 % off
    source = np.full((H, W), DepthSource.PLANE, dtype=np.uint8)
    source[:, W // 2 :] = DepthSource.LAYOUT
    source[: H // 4, W // 2 :] = DepthSource.FILLED
    errors = view_errors(gt, None, np.full((H, W), np.nan), gt, plane_aware=plane, source=source)
    assert errors["plane_aware_plane"]["abs_rel"] < 1e-6
    assert errors["plane_aware_plane"]["gt_coverage"] == pytest.approx(0.5)
    assert errors["plane_aware_layout"]["abs_rel"] == pytest.approx(0.2, abs=1e-5)
    assert errors["plane_aware_layout"]["gt_coverage"] == pytest.approx(0.5 * 0.75)
    assert errors["plane_aware_chart"] is None and errors["plane_aware_initial"] is None
    assert errors["plane_aware_supervised"]["gt_coverage"] == pytest.approx(0.5 + 0.5 * 0.75)


def test_views_without_planes_or_measured_maps_give_none():
    gt = _wall()
    errors = view_errors(gt, gt, gt, gt)
    assert errors["raw"]["abs_rel"] < 1e-6 and errors["chart"]["delta_1_25_pct"] == 100.0
    for key in (
        "plane_aware",
        "chart_measured",
        "chart_filled",
        "plane_aware_measured",
        "plane_aware_filled",
        "plane_aware_supervised",
        "plane_aware_layout",
    ):
        assert errors[key] is None


def test_nearest_resampling_keeps_labels():
    labels = np.arange(12).reshape(3, 4)
    big = nearest_at_size(labels, (6, 8))
    assert big.shape == (6, 8) and set(np.unique(big)) == set(range(12))
    assert (big[::2, ::2] == labels).all()
    rgb = nearest_at_size(np.dstack([labels] * 3), (6, 8))
    assert rgb.shape == (6, 8, 3)


def test_error_and_source_colours():
    gt = _wall()
    wrong = gt * np.where(np.arange(W) < W // 2, 1.0, 1.0 + ERROR_CAP)
    error = relative_error(wrong, gt)
    assert np.nanmax(error[:, : W // 2]) == 0 and np.allclose(error[:, W // 2 :], ERROR_CAP)
    rgb = error_colours(error)
    assert rgb[:, W // 2 :].astype(int).sum() > 3 * rgb[:, : W // 2].astype(int).sum()
    assert (error_colours(np.full((2, 2), np.nan)) == 0).all()
    source = np.array([[DepthSource.PLANE, DepthSource.CHART], [DepthSource.INITIAL, DepthSource.INVALID]], np.uint8)
    coloured = source_colours(source)
    assert tuple(coloured[0, 0]) == SOURCE_COLOURS[DepthSource.PLANE]
    assert tuple(coloured[1, 0]) == SOURCE_COLOURS[DepthSource.INITIAL]


def test_sheet_has_five_panels_per_view():
    gt = _wall()
    image = np.full((H, W, 3), 128, dtype=np.uint8)
    source = np.full((H, W), DepthSource.PLANE, dtype=np.uint8)
    rows = [
        SheetRow("a", image, gt, 1.5 * gt, gt, source),
        SheetRow("b", image, gt, None, None, None),
    ]
    one = depth_error_sheet(rows[:1], thumb_width=64)
    two = depth_error_sheet(rows, thumb_width=64)
    assert two.width == one.width and two.height > 1.8 * one.height
    assert one.width >= 5 * 64
    pixels = np.asarray(one)
    # The chart panel (third) shows a 50 % error everywhere: brighter than the exact plane panel.
    third, fourth = pixels[:H, 2 * 68 + 4 : 2 * 68 + 60], pixels[:H, 3 * 68 + 4 : 3 * 68 + 60]
    assert third.mean() > fourth.mean() + 50
