"""The global planes as targets of plane-aware cameras: planes.json plus each plane's 3D points.

A plane's points are the pixels its member views label with it, lifted with those views'
plane-aware depth (`work/planes/`); members that are not training views (generated views
merged in by an earlier loop) keep no depth there and are skipped.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.generative.novel_cameras import PlaneTarget
from g4splat.job.layout import PLANES_JSON
from g4splat.planes.files import ViewPlaneDepth


def lift_plane_points(depth: ViewPlaneDepth, camera: Camera, local_id: int) -> np.ndarray:
    """[M, 3] world points of the pixels `depth.labels` marks `local_id` with a valid depth.

    `camera` must have the maps' size.
    """
    mask = (depth.labels == local_id) & np.isfinite(depth.depth) & (depth.depth > 0)
    if not mask.any():
        return np.zeros((0, 3))
    return camera.unproject_depth(np.where(mask, depth.depth, 0.0))[mask]


def plane_targets(
    out_dir: Path,
    depths: Mapping[str, ViewPlaneDepth],
    cameras: Mapping[str, Camera],
    *,
    max_points: int,
    seed: int,
) -> list[PlaneTarget]:
    """The fitted planes of `out_dir/planes.json` with their lifted points, largest first.

    Args:
        depths: plane-aware depth per view name (`load_plane_depths`).
        cameras: the camera at its maps' size of each view whose points count (members
            without one are skipped).
        max_points: each plane keeps at most this many points (a seeded subsample).
        seed: seeds the subsample.
    Returns:
        One target per fitted plane with at least one lifted point, by lifted point count
        (before subsampling), descending.
    """
    doc = json.loads((Path(out_dir) / PLANES_JSON).read_text())
    rng = np.random.default_rng(seed)
    targets, counts = [], []
    for plane in doc["planes"]:
        if not plane["fitted"]:
            continue
        parts = [
            lift_plane_points(depths[view], cameras[view], int(local_id))
            for view, local_id in plane["members"]
            if view in depths and view in cameras
        ]
        points = np.concatenate(parts) if parts else np.zeros((0, 3))
        if not len(points):
            continue
        counts.append(len(points))
        if len(points) > max_points:
            points = points[rng.choice(len(points), max_points, replace=False)]
        targets.append(
            PlaneTarget(
                plane_id=int(plane["id"]),
                normal=np.asarray(plane["normal"], dtype=np.float64),
                offset=float(plane["offset"]),
                centroid=np.asarray(plane["centroid"], dtype=np.float64),
                points=points,
            )
        )
    order = np.argsort(-np.asarray(counts), kind="stable")
    return [targets[i] for i in order]

