"""The picture of `g4splat bench depth`: per training view, where each depth is wrong.

One row per view: the image, the ground-truth depth, the chart depth's relative error, the
plane-aware depth's relative error and where each plane-aware pixel came from (plane, chart,
filled-in chart, aligned initial depth, invalid). Errors share one scale (0 to `ERROR_CAP`), depths one range per
view, so rows compare at a glance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from PIL import Image

from g4splat.planes.plane_depth import DepthSource
from g4splat.synth.contact_sheet import Thumbnail, contact_sheet

ERROR_CAP = 0.5
"""Relative errors at or above this share the top colour."""

SOURCE_COLOURS = {
    DepthSource.INVALID: (0, 0, 0),
    DepthSource.PLANE: (66, 135, 245),
    DepthSource.CHART: (170, 170, 170),
    DepthSource.INITIAL: (245, 150, 40),
    DepthSource.FILLED: (80, 80, 80),
    DepthSource.LAYOUT: (60, 200, 90),
    DepthSource.NEAR_MEASURED: (140, 210, 230),
}
_UNKNOWN = (0, 0, 0)


def _colour_mapped(values: np.ndarray, lo: float, hi: float, name: str) -> np.ndarray:
    from matplotlib import colormaps

    known = np.isfinite(values)
    scaled = np.clip((np.where(known, values, lo) - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    rgb = (colormaps[name](scaled)[..., :3] * 255).astype(np.uint8)
    rgb[~known] = _UNKNOWN
    return rgb


def depth_colours(depth: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """[H, W] depth (NaN or <= 0 unknown) -> [H, W, 3] uint8, near dark to far bright; unknown black."""
    return _colour_mapped(np.where(depth > 0, depth, np.nan), lo, hi, "turbo")


def relative_error(depth: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """[H, W] |depth - gt| / gt where both are known (gt > 0, depth finite and > 0), else NaN."""
    ok = np.isfinite(depth) & (depth > 0) & (gt > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, np.abs(depth - gt) / np.where(gt > 0, gt, 1.0), np.nan)


def error_colours(error: np.ndarray) -> np.ndarray:
    """[H, W] relative error (NaN unknown) -> [H, W, 3] uint8 on 0..ERROR_CAP; unknown black."""
    return _colour_mapped(error, 0.0, ERROR_CAP, "magma")


def source_colours(source: np.ndarray) -> np.ndarray:
    """[H, W] DepthSource codes -> [H, W, 3] uint8 in SOURCE_COLOURS."""
    rgb = np.zeros((*source.shape, 3), dtype=np.uint8)
    for kind, colour in SOURCE_COLOURS.items():
        rgb[source == kind] = colour
    return rgb


@dataclass(frozen=True)
class SheetRow:
    """One view's maps, all [H, W] at the ground truth's size (image [H, W, 3] uint8).

    plane_aware and source are None for a view the planes stage did not publish."""

    name: str
    image: np.ndarray
    gt: np.ndarray
    chart: np.ndarray | None
    plane_aware: np.ndarray | None
    source: np.ndarray | None


def _blank(shape: tuple[int, int]) -> np.ndarray:
    return np.zeros((*shape, 3), dtype=np.uint8)


def depth_error_sheet(rows: Sequence[SheetRow], thumb_width: int = 192) -> Image.Image:
    """Five thumbnails a row (image, gt depth, chart error, plane-aware error, source) per view."""
    thumbs = []
    for row in rows:
        known = row.gt[row.gt > 0]
        lo, hi = (float(np.percentile(known, 2)), float(np.percentile(known, 98))) if len(known) else (0.0, 1.0)
        shape = row.gt.shape
        thumbs += [
            Thumbnail(f"{row.name} image", row.image),
            Thumbnail("gt depth", depth_colours(row.gt, lo, hi)),
            Thumbnail(
                "chart error",
                error_colours(relative_error(row.chart, row.gt)) if row.chart is not None else _blank(shape),
            ),
            Thumbnail(
                "plane-aware error",
                error_colours(relative_error(row.plane_aware, row.gt)) if row.plane_aware is not None else _blank(shape),
            ),
            Thumbnail(
                "source: plane/chart/filled",
                source_colours(row.source) if row.source is not None else _blank(shape),
            ),
        ]
    return contact_sheet(thumbs, columns=5, thumb_width=thumb_width)
