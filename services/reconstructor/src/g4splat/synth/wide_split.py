"""The `wide` split: training views from different corners of the room, sharing little.

G4Splat's sparse-view case is a room seen by a few photos most of whose surfaces only one of
them sees. Along a walked path, evenly spaced views still overlap their neighbours; the wide
split picks `count` views of the largest nested training set (so the test views stay the
same 85) whose largest pairwise overlap is smallest, overlap measured exactly on the
ground-truth depth: the share of one view's surface points another view sees unoccluded.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations
from pathlib import Path

import numpy as np
from g4splat_shared.camera import Camera

WIDE_SPLIT_FILE = "split-wide.json"
OVERLAP_STRIDE = 8
"""Overlap is measured on every 8th pixel of each view (both directions)."""
OCCLUSION_TOLERANCE = 0.03
"""A point is seen by another view when its depth there is within 3 % of that view's depth."""


def view_overlap(
    depth_a: np.ndarray, camera_a: Camera, depth_b: np.ndarray, camera_b: Camera, *, stride: int, tolerance: float
) -> float:
    """Share of view a's surface points (every `stride`-th pixel with depth > 0) that view b
    sees: inside its image, in front of it and not occluded (|z - depth_b| <= tolerance * z).

    Args:
        depth_a, depth_b: [H, W] z-depth, 0 = none; camera_a, camera_b: their cameras.
    """
    rows, cols = np.mgrid[0 : depth_a.shape[0] : stride, 0 : depth_a.shape[1] : stride]
    z = depth_a[rows, cols]
    keep = z > 0
    if not keep.any():
        return 0.0
    points = camera_a.unproject_depth(np.asarray(depth_a, dtype=np.float64))[rows[keep], cols[keep]]
    uv, zb = camera_b.project(points)
    u, v = np.rint(uv[:, 0]), np.rint(uv[:, 1])
    inside = (zb > 0) & (u >= 0) & (u < camera_b.width) & (v >= 0) & (v < camera_b.height)
    seen = np.zeros(len(points), dtype=bool)
    there = depth_b[v[inside].astype(int), u[inside].astype(int)]
    seen[inside] = (there > 0) & (np.abs(zb[inside] - there) <= tolerance * zb[inside])
    return float(seen.mean())


def overlap_matrix(depths: Sequence[np.ndarray], cameras: Sequence[Camera]) -> np.ndarray:
    """[N, N] `view_overlap` of every ordered pair (1 on the diagonal)."""
    n = len(cameras)
    out = np.eye(n)
    for i in range(n):
        for j in range(n):
            if i != j:
                out[i, j] = view_overlap(
                    depths[i], cameras[i], depths[j], cameras[j], stride=OVERLAP_STRIDE, tolerance=OCCLUSION_TOLERANCE
                )
    return out


def widest_views(overlap: np.ndarray, count: int) -> tuple[int, ...]:
    """The `count` indices whose largest pairwise overlap (max of both directions) is smallest,
    the smallest total overlap among equals, then the lowest indices (exhaustive).

    Raises:
        ValueError: fewer than `count` views.
    """
    if len(overlap) < count:
        raise ValueError(f"{len(overlap)} views cannot give {count}")
    pair = np.maximum(overlap, overlap.T)
    best, best_key = None, None
    for chosen in combinations(range(len(overlap)), count):
        sub = pair[np.ix_(chosen, chosen)][np.triu_indices(count, 1)]
        key = (round(float(sub.max()), 9), round(float(sub.sum()), 9))
        if best_key is None or key < best_key:
            best, best_key = chosen, key
    return tuple(best)


def write_wide_split(root: Path, count: int) -> Path:
    """`root/split-wide.json`: the `count` widest views of the scene's largest split-N.json, with
    its test views. Reads the ground-truth depth; returns the file's path.

    Raises:
        ValueError: the scene has no split-N.json with at least `count` views, or no gt depth.
    """
    from g4splat_shared.scene_io import Split, load_scene, write_split

    root = Path(root)
    sizes = sorted(int(p.stem.split("-")[1]) for p in root.glob("split-*.json") if p.stem.split("-")[1].isdigit())
    sizes = [s for s in sizes if s >= count]
    if not sizes:
        raise ValueError(f"{root} has no split-N.json with at least {count} views")
    scene = load_scene(root, split_file=f"split-{sizes[-1]}.json")
    pool = scene.train_names()
    depths = [scene.read_gt_depth(name) for name in pool]
    if any(d is None for d in depths) or scene.cameras is None:
        raise ValueError(f"{root} lacks the ground-truth depth or cameras of its training views")
    overlap = overlap_matrix(depths, [scene.cameras[n] for n in pool])
    chosen = widest_views(overlap, count)
    path = root / WIDE_SPLIT_FILE
    write_split(path, Split(train=[pool[i] for i in chosen], test=scene.test_names()))
    return path
