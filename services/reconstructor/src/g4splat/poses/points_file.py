"""`work/points/points3D.ply`: the initial sparse points handed to training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from g4splat_shared.scene_io import SparsePoints
from g4splat_shared.scene_io.ply import read_vertex_ply, write_vertex_ply

from g4splat.job.layout import POINTS_FILE

"""Relative to the job folder."""


def write_points(out_dir: Path, points: SparsePoints) -> Path:
    xyz = points.xyz.astype(np.float32)
    rgb = points.rgb.astype(np.uint8)
    columns = {
        "x": xyz[:, 0],
        "y": xyz[:, 1],
        "z": xyz[:, 2],
        "red": rgb[:, 0],
        "green": rgb[:, 1],
        "blue": rgb[:, 2],
        "error": points.error.astype(np.float32),
    }
    return write_vertex_ply(Path(out_dir) / POINTS_FILE, columns)


def read_points(out_dir: Path) -> SparsePoints:
    """The points the `points` stage wrote (ids 1..N)."""
    path = Path(out_dir) / POINTS_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: the points stage has not run")
    c = read_vertex_ply(path)
    n = len(c["x"])
    return SparsePoints(
        xyz=np.stack([c["x"], c["y"], c["z"]], axis=1).astype(np.float64),
        rgb=np.stack([c["red"], c["green"], c["blue"]], axis=1),
        error=c["error"].astype(np.float64),
        ids=np.arange(1, n + 1),
    )
