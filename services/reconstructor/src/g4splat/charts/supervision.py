"""Chart depth and normals as the structure supervision of surfel training (MAtCha's `matcha` row).

The charts are computed at chart resolution; a training view gets them resampled to its own
camera: depth bilinearly in inverse depth, normals bilinearly and renormalised (camera-frame
normals do not change when only the intrinsics are rescaled).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import torch
import torch.nn.functional as F
from torch import Tensor

from g4splat.charts.chart_set import Chart, ChartSet
from g4splat.depth_init.resample import resample_depth
from g4splat.train.views import TrainView


def chart_maps_at(chart: Chart, width: int, height: int) -> tuple[Tensor, Tensor]:
    """The chart's depth [height, width] (NaN where unknown) and unit normals [height, width, 3]."""
    depth = torch.from_numpy(chart.depth).float()
    resized, _ = resample_depth(depth, torch.ones_like(depth), width, height)
    normals = torch.from_numpy(chart.normals).float().permute(2, 0, 1)[None]
    normals = F.interpolate(normals, size=(height, width), mode="bilinear", align_corners=False)[0].permute(1, 2, 0)
    return resized, F.normalize(normals, dim=-1)


def with_chart_supervision(views: Sequence[TrainView], charts: ChartSet) -> list[TrainView]:
    """`views` with their chart's depth and normals as supervision; views without a chart unchanged."""
    by_name = {c.name: c for c in charts.charts}
    out = []
    for view in views:
        chart = by_name.get(view.name)
        if chart is None:
            out.append(view)
            continue
        depth, normals = chart_maps_at(chart, view.camera.width, view.camera.height)
        out.append(replace(view, depth=depth, normals=normals))
    return out
