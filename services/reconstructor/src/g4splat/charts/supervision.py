"""Chart depth and normals as the structure supervision of surfel training (MAtCha's `matcha` row).

The charts are computed at chart resolution; a training view gets them resampled to its own
camera: depth bilinearly in inverse depth, normals bilinearly and renormalised (camera-frame
normals do not change when only the intrinsics are rescaled). Only pixels whose chart started
from a measured depth supervise: where the initial depth was a hole (stereo without a match),
the chart holds an interpolation that carries no evidence. A dense monocular prior, as in
MAtCha, measures every pixel.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import torch
import torch.nn.functional as F
from torch import Tensor

from g4splat.charts.chart_set import Chart, ChartSet
from g4splat.depth_init.resample import resample_depth
from g4splat.render.views import TrainView


def chart_maps_at(chart: Chart, width: int, height: int) -> tuple[Tensor, Tensor, Tensor]:
    """The chart resampled to [height, width].

    Returns:
        depth [height, width] (NaN where unknown), unit normals [height, width, 3], and the
        measured mask [height, width] bool (at least half of the footprint measured).
    """
    depth = torch.from_numpy(chart.depth).float()
    resized, _ = resample_depth(depth, torch.ones_like(depth), width, height)
    maps = torch.cat([torch.from_numpy(chart.normals).float(), torch.from_numpy(chart.measured).float()[..., None]], -1)
    if width * height < depth.numel():
        maps = F.interpolate(maps.permute(2, 0, 1)[None], size=(height, width), mode="area")
    else:
        maps = F.interpolate(maps.permute(2, 0, 1)[None], size=(height, width), mode="bilinear", align_corners=False)
    maps = maps[0].permute(1, 2, 0)
    return resized, F.normalize(maps[..., :3], dim=-1), maps[..., 3] >= 0.5


def with_chart_supervision(views: Sequence[TrainView], charts: ChartSet) -> list[TrainView]:
    """`views` with their chart's depth and normals as supervision on the chart's measured pixels.

    Views without a chart are returned unchanged.
    """
    by_name = {c.name: c for c in charts.charts}
    out = []
    for view in views:
        chart = by_name.get(view.name)
        if chart is None:
            out.append(view)
            continue
        depth, normals, measured = chart_maps_at(chart, view.camera.width, view.camera.height)
        if view.supervision_mask is not None:
            measured &= view.supervision_mask.bool()
        out.append(replace(view, depth=depth, normals=normals, supervision_mask=measured & torch.isfinite(depth)))
    return out
