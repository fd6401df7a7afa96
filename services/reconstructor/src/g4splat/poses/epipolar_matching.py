"""Descriptor matching guided by known poses: candidates must lie near the epipolar line.

With the cameras known, a keypoint's match can only lie on its epipolar line, so the nearest
and second-nearest descriptors of the ratio test are searched among those candidates only. On
sparse, wide-baseline views of repetitive indoor texture (wallpaper, tiles) an unrestricted
ratio test rejects most true matches, because the pattern repeats elsewhere in the image; the
epipolar band removes those look-alikes. Every match returned satisfies the epipolar constraint
by construction, so it needs no further geometric verification.
"""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera


def fundamental_matrix(camera1: Camera, camera2: Camera) -> np.ndarray:
    """[3, 3] F with x2^T F x1 = 0 for pixels x1, x2 (OpenCV convention) of one world point."""
    relative = camera2.world_to_camera @ camera1.camera_to_world
    R, t = relative[:3, :3], relative[:3, 3]
    t_cross = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    F = np.linalg.inv(camera2.K).T @ t_cross @ R @ np.linalg.inv(camera1.K)
    return F / np.linalg.norm(F)


def epipolar_distances(points1: np.ndarray, points2: np.ndarray, F: np.ndarray) -> np.ndarray:
    """[N, M] symmetric epipolar distance in pixels: the larger of the distance of x2 to the
    line F x1 and of x1 to the line F^T x2.

    Args:
        points1: [N, 2] pixels in image 1; points2: [M, 2] pixels in image 2; F: [3, 3].
    """
    h1 = np.concatenate([points1, np.ones((len(points1), 1))], axis=1)
    h2 = np.concatenate([points2, np.ones((len(points2), 1))], axis=1)
    lines2 = h1 @ F.T
    lines1 = h2 @ F
    algebraic = np.abs(lines2 @ h2.T)
    in_image2 = algebraic / np.maximum(np.linalg.norm(lines2[:, :2], axis=1), 1e-12)[:, None]
    in_image1 = algebraic / np.maximum(np.linalg.norm(lines1[:, :2], axis=1), 1e-12)[None, :]
    return np.maximum(in_image1, in_image2)


def match_along_epipolar_lines(
    points1: np.ndarray,
    descriptors1: np.ndarray,
    points2: np.ndarray,
    descriptors2: np.ndarray,
    F: np.ndarray,
    *,
    max_epipolar_error: float = 4.0,
    max_ratio: float = 0.8,
    max_distance: float = 0.7,
) -> np.ndarray:
    """Mutual nearest-neighbour matches with a ratio test, within the epipolar band.

    Descriptor distance is the angle between L2-normalised descriptors (COLMAP's SIFT matcher
    measure; `max_ratio` and `max_distance` are its defaults).

    Args:
        points1: [N, 2] keypoints of image 1 (pixels); descriptors1: [N, D].
        points2: [M, 2] keypoints of image 2; descriptors2: [M, D].
        F: [3, 3] fundamental matrix from image 1 to image 2 (`fundamental_matrix`).
        max_epipolar_error: pixels; candidates farther from the epipolar line are ignored.
        max_ratio: best angle must be below this times the second best among candidates.
        max_distance: best angle must be below this (radians).
    Returns:
        [K, 2] int64 (index in image 1, index in image 2), sorted by the first column.
    """
    if len(points1) == 0 or len(points2) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d1 = _normalised(descriptors1)
    d2 = _normalised(descriptors2)
    similarity = d1 @ d2.T
    similarity[epipolar_distances(points1, points2, F) > max_epipolar_error] = -np.inf
    forward = _ratio_matches(similarity, max_ratio, max_distance)
    backward = _ratio_matches(similarity.T, max_ratio, max_distance)
    rows = np.flatnonzero(forward >= 0)
    mutual = rows[backward[forward[rows]] == rows]
    return np.stack([mutual, forward[mutual]], axis=1).astype(np.int64)


def _normalised(descriptors: np.ndarray) -> np.ndarray:
    d = np.asarray(descriptors, dtype=np.float32)
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def _ratio_matches(similarity: np.ndarray, max_ratio: float, max_distance: float) -> np.ndarray:
    """[N] index of each row's accepted match, -1 where the tests reject it."""
    n_cols = similarity.shape[1]
    if n_cols == 1:
        best = np.zeros(len(similarity), dtype=np.int64)
        second = np.full(len(similarity), -np.inf, dtype=similarity.dtype)
    else:
        top2 = np.argpartition(-similarity, 1, axis=1)[:, :2]
        values = np.take_along_axis(similarity, top2, axis=1)
        order = np.argsort(-values, axis=1)
        best = np.take_along_axis(top2, order[:, :1], axis=1)[:, 0]
        second = np.take_along_axis(values, order[:, 1:2], axis=1)[:, 0]
    best_sim = similarity[np.arange(len(similarity)), best]
    with np.errstate(invalid="ignore"):
        best_angle = np.arccos(np.clip(best_sim, -1.0, 1.0))
        second_angle = np.where(np.isfinite(second), np.arccos(np.clip(second, -1.0, 1.0)), np.pi)
    ok = np.isfinite(best_sim) & (best_angle <= max_distance) & (best_angle < max_ratio * second_angle)
    return np.where(ok, best, -1)
