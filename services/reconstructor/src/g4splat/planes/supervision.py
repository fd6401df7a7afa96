"""Plane-aware depth and normals as the structure supervision of surfel training (`pm` rows).

The planes stage works at chart resolution; a training view gets the maps resampled to its own
camera like the chart supervision: depth in inverse depth over valid pixels (invalid stays
NaN, never 0), normals bilinearly over valid pixels and renormalised. FILLED pixels (the
chart's interpolation across stereo holes) do not supervise, as in the `matcha` rows: measured
on the procedural rooms their depth is 16-28 % off on average per room (`g4splat bench depth`), and
supervising them made `pm` worse than `matcha`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from g4splat.planes.files import ViewPlaneDepth, load_plane_depths
from g4splat.render.views import TrainView


def plane_maps_at(view: ViewPlaneDepth, width: int, height: int) -> tuple[Tensor, Tensor]:
    """The view's plane-aware depth [height, width] (NaN where invalid or FILLED) and unit
    normals [height, width, 3] (zero where no valid normal reaches a pixel)."""
    from g4splat.depth_init.resample import resample_depth
    from g4splat.planes.plane_depth import DepthSource

    supervised = np.where(view.source == DepthSource.FILLED, np.nan, view.depth).astype(np.float32)
    depth = torch.from_numpy(supervised)
    resized, _ = resample_depth(depth, torch.ones_like(depth), width, height)
    normals = torch.from_numpy(view.normals).float()
    valid = torch.isfinite(normals).all(dim=-1) & torch.isfinite(depth)
    stacked = torch.where(valid[..., None], normals, torch.zeros_like(normals)).permute(2, 0, 1)[None]
    mode = "area" if width * height < depth.numel() else "bilinear"
    kwargs = {} if mode == "area" else {"align_corners": False}
    normals_out = F.interpolate(stacked, size=(height, width), mode=mode, **kwargs)[0].permute(1, 2, 0)
    return resized, F.normalize(normals_out, dim=-1)


def with_plane_supervision(
    views: Sequence[TrainView], out_dir: Path, planes: Mapping[str, ViewPlaneDepth] | None = None
) -> list[TrainView]:
    """`views` with their plane-aware depth and normals as supervision (`load_plane_depths`
    of `out_dir` unless `planes` is given); views the planes stage did not see are unchanged."""
    by_name = load_plane_depths(out_dir) if planes is None else planes
    out = []
    for view in views:
        plane = by_name.get(view.name)
        if plane is None:
            out.append(view)
            continue
        depth, normals = plane_maps_at(plane, view.camera.width, view.camera.height)
        out.append(replace(view, depth=depth, normals=normals))
    return out
