"""One Manhattan frame for the whole scene, from every view's line segments and known rotation.

A segment from pixel a to pixel b is the image of a 3D line lying in the segment's
interpretation plane, the plane through the camera centre and both ends, with camera-frame
normal n_c = K^-1 a x K^-1 b. A world direction d can be the direction of that line only if
d . R^T n_c = 0 (R the world-to-camera rotation). Because every view's rotation is known, all
views vote in one world frame: the up direction is given (the poses stage's), the two
horizontal axes are the angle theta that makes the most segment length lie along d(theta) or
d(theta + 90 deg), and a Gauss-Newton refinement on the inliers turns the whole frame.
Vertical global planes (walls) vote for theta beside the segments.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from g4splat.layout.segments import Segments


class _Axis:
    X, Y, UP = 0, 1, 2


@dataclass(frozen=True)
class ManhattanFrame:
    """The scene's three orthogonal directions (world coordinates).

    Attributes:
        axes: [3, 3] rows: x (horizontal), y (horizontal), up; right-handed, orthonormal.
        inlier_share: share of the voting segment length consistent with one of the axes.
        up_change_deg: angle between the given up direction and `axes[2]`.
    """

    axes: np.ndarray
    inlier_share: float
    up_change_deg: float

    @property
    def up(self) -> np.ndarray:
        return self.axes[_Axis.UP]


@dataclass(frozen=True)
class SegmentView:
    """One view's segments with its camera, as the frame estimation reads them.

    Attributes:
        segments: the view's segments; K: [3, 3] intrinsics; R: [3, 3] world-to-camera rotation.
    """

    segments: Segments
    K: np.ndarray
    R: np.ndarray


def interpretation_normals(segments: Segments, K: np.ndarray, R: np.ndarray) -> np.ndarray:
    """[N, 3] world-frame unit normals of the segments' interpretation planes."""
    Kinv = np.linalg.inv(np.asarray(K, dtype=np.float64))
    ends = np.concatenate([segments.endpoints, np.ones((len(segments), 2, 1))], axis=-1) @ Kinv.T
    n_c = np.cross(ends[:, 0], ends[:, 1])
    n_c /= np.maximum(np.linalg.norm(n_c, axis=1, keepdims=True), 1e-12)
    return n_c @ np.asarray(R, dtype=np.float64)


def _horizontal_basis(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    a = helper - (helper @ up) * up
    a /= np.linalg.norm(a)
    return a, np.cross(up, a)


def _frame(up: np.ndarray, theta: float) -> np.ndarray:
    a, b = _horizontal_basis(up)
    x = np.cos(theta) * a + np.sin(theta) * b
    return np.stack([x, np.cross(up, x), up])


def _soft_inlier(sine: np.ndarray, tolerance: float) -> np.ndarray:
    angle = np.arcsin(np.clip(np.abs(sine), 0.0, 1.0))
    return np.clip(1.0 - (angle / tolerance) ** 2, 0.0, None)


def _rodrigues(omega: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(omega)
    if angle < 1e-15:
        return np.eye(3)
    k = omega / angle
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx


def _orthonormal(axes: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(axes)
    out = u @ vt
    if np.linalg.det(out) < 0:
        out[1] *= -1
    return out


def assign_axes(normals: np.ndarray, axes: np.ndarray, tolerance: float) -> np.ndarray:
    """[N] int axis index (0 x, 1 y, 2 up) each interpretation normal [N, 3] is consistent with,
    -1 where none is within `tolerance` radians or two are (a segment through two vanishing
    points, such as one on the horizon, says nothing about which)."""
    residual = np.arcsin(np.clip(np.abs(normals @ axes.T), 0.0, 1.0))
    order = np.sort(residual, axis=1)
    best = np.argmin(residual, axis=1)
    ok = (order[:, 0] < tolerance) & (order[:, 1] >= tolerance)
    return np.where(ok, best, -1)


def estimate_manhattan_frame(
    views: Sequence[SegmentView],
    up: np.ndarray,
    *,
    tolerance_deg: float,
    theta_step_deg: float,
    refine_iterations: int,
    max_up_change_deg: float,
    plane_normals: np.ndarray | None = None,
    plane_weight: float = 0.0,
) -> ManhattanFrame:
    """The scene's Manhattan frame, voted by the segments of every view.

    Args:
        views: segments and cameras; segment votes are weighted by length in pixels over the
            view's longest segment, so each view counts about equally.
        up: [3] world up direction (the poses stage's estimate).
        tolerance_deg: a segment is consistent with a direction within this angle.
        theta_step_deg: step of the exhaustive search over the horizontal axes' angle.
        refine_iterations: Gauss-Newton steps over the whole rotation on the inliers.
        max_up_change_deg: a refinement that tilts up further than this is discarded (too
            few vertical segments to trust it) and the search's frame is kept.
        plane_normals: [P, 3] world normals of global planes; the vertical ones (within 20
            degrees) vote for the horizontal axes.
        plane_weight: their total vote, as a multiple of the segments' total.
    Returns:
        ManhattanFrame. With no usable segment and no plane the horizontal axes are
        arbitrary (theta = 0) and inlier_share is 0.
    """
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    tol = np.radians(tolerance_deg)
    normals, weights = [], []
    for view in views:
        if len(view.segments) == 0:
            continue
        lengths = view.segments.lengths
        normals.append(interpretation_normals(view.segments, view.K, view.R))
        weights.append(lengths / lengths.max())
    n = np.concatenate(normals) if normals else np.zeros((0, 3))
    w = np.concatenate(weights) if weights else np.zeros(0)
    horizontal = np.abs(n @ up) >= np.sin(tol)
    thetas = np.radians(np.arange(0.0, 90.0, theta_step_deg))
    a, b = _horizontal_basis(up)
    scores = np.zeros(len(thetas))
    nh, wh = n[horizontal], w[horizontal]
    for i, theta in enumerate(thetas):
        d1 = np.cos(theta) * a + np.sin(theta) * b
        d2 = np.cross(up, d1)
        scores[i] = np.sum(wh * np.maximum(_soft_inlier(nh @ d1, tol), _soft_inlier(nh @ d2, tol)))
    if plane_normals is not None and len(plane_normals) and plane_weight > 0:
        p = np.asarray(plane_normals, dtype=np.float64).reshape(-1, 3)
        p = p[np.abs(p @ up) < np.sin(np.radians(20.0))]
        if len(p):
            angle = np.arctan2(p @ b, p @ a)
            diff = np.abs(((angle[None, :] - thetas[:, None]) + np.pi / 4) % (np.pi / 2) - np.pi / 4)
            kernel = np.clip(1.0 - (diff / tol) ** 2, 0.0, None)
            scores += plane_weight * max(float(w.sum()), 1.0) * kernel.mean(axis=1)
    theta = float(thetas[int(np.argmax(scores))]) if scores.max() > 0 else 0.0
    axes = _frame(up, theta)
    searched = axes
    for _ in range(refine_iterations):
        label = assign_axes(n, axes, tol)
        use = label >= 0
        if use.sum() < 3:
            break
        axis = axes[label[use]]
        r = np.sum(n[use] * axis, axis=1)
        J = np.cross(axis, n[use])
        A = (J * w[use, None]).T @ J + 1e-9 * np.eye(3)
        omega = -np.linalg.solve(A, (J * w[use, None]).T @ r)
        axes = _orthonormal(axes @ _rodrigues(omega).T)
    change = float(np.degrees(np.arccos(np.clip(axes[_Axis.UP] @ up, -1.0, 1.0))))
    if change > max_up_change_deg:
        axes, change = searched, 0.0
    label = assign_axes(n, axes, tol)
    share = float(w[label >= 0].sum() / w.sum()) if w.sum() > 0 else 0.0
    return ManhattanFrame(axes=axes, inlier_share=share, up_change_deg=change)


def vanishing_points(axes: np.ndarray, K: np.ndarray, R: np.ndarray) -> np.ndarray:
    """[3, 3] homogeneous image vanishing points (rows, unit norm) of the frame's axes in a view:
    v = K R d. Finite points have a non-zero third coordinate; divide by it for pixels."""
    v = (np.asarray(K, dtype=np.float64) @ np.asarray(R, dtype=np.float64) @ np.asarray(axes).T).T
    return v / np.linalg.norm(v, axis=1, keepdims=True)
