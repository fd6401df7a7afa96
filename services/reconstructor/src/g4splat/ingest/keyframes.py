"""Keyframe choice for video input: sharp frames, evenly spread, never bunched together."""

from __future__ import annotations

import numpy as np


def laplacian_variance(gray: np.ndarray) -> float:
    """Sharpness of a frame: variance of its 4-neighbour Laplacian (Pech-Pacheco et al., 2000).

    Args:
        gray: [H, W] intensities (any real dtype, any range; only ratios between frames of one
            video matter), H, W >= 3.
    Returns:
        The variance over interior pixels; larger is sharper, 0 for a flat image.
    """
    g = np.asarray(gray, dtype=np.float64)
    if g.ndim != 2 or min(g.shape) < 3:
        raise ValueError(f"gray must be [H, W] with H, W >= 3, got {g.shape}")
    lap = g[:-2, 1:-1] + g[2:, 1:-1] + g[1:-1, :-2] + g[1:-1, 2:] - 4.0 * g[1:-1, 1:-1]
    return float(lap.var())


def min_keyframe_gap(frame_count: int, target: int, gap_fraction: float) -> int:
    """Fewest frames between two keyframes: `gap_fraction` of the even spacing, at least 1."""
    return max(1, int(gap_fraction * frame_count / max(target, 1)))


def select_keyframes(sharpness: np.ndarray, target: int, min_gap: int) -> list[int]:
    """Pick about `target` frames: the sharpest of each of `target` equal stretches of the video.

    A stretch's frames closer than `min_gap` to the previous pick are not candidates, so two
    picks are always at least `min_gap` apart; a stretch left without candidates contributes
    nothing (only possible when `min_gap` exceeds the stretch length).

    Args:
        sharpness: [N] per-frame sharpness (e.g. `laplacian_variance`), in decoding order.
        target: how many keyframes to aim for, >= 1; all N frames when N <= target.
        min_gap: minimum index distance between two picks, >= 1.
    Returns:
        Increasing frame indices; ties go to the earlier frame.
    """
    s = np.asarray(sharpness, dtype=np.float64).reshape(-1)
    n = len(s)
    if target < 1 or min_gap < 1:
        raise ValueError(f"target and min_gap must be >= 1, got {target} and {min_gap}")
    if n <= target:
        return list(range(n))
    bounds = np.linspace(0, n, target + 1).round().astype(int)
    picked: list[int] = []
    for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
        first = max(int(start), picked[-1] + min_gap) if picked else int(start)
        if first >= stop:
            continue
        picked.append(first + int(np.argmax(s[first:stop])))
    return picked
