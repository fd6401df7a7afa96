"""Plane fits: least squares (optionally pulled toward a prior normal) and seeded RANSAC.

A plane is (n, d) with |n| = 1: the points x on it satisfy n . x = d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Plane:
    """Attributes:
    normal: [3] unit normal.
    offset: d in n . x = d (signed distance of the plane from the origin along n).
    centroid: [3] mean of the points it was fitted to (lies on the plane).
    """

    normal: np.ndarray
    offset: float
    centroid: np.ndarray

    def distances(self, points: np.ndarray) -> np.ndarray:
        """[N] signed distances of [N, 3] points (positive on the normal's side)."""
        return points @ self.normal - self.offset

    def oriented(self, direction: np.ndarray) -> Plane:
        """The same plane with its normal flipped, if needed, to have n . direction >= 0."""
        if float(self.normal @ direction) >= 0:
            return self
        return Plane(normal=-self.normal, offset=-self.offset, centroid=self.centroid)


@dataclass(frozen=True)
class RansacResult:
    """Attributes:
    plane: the refitted plane.
    inliers: [N] bool, points within the residual of `plane`.
    """

    plane: Plane
    inliers: np.ndarray


def least_squares_plane(
    points: np.ndarray, prior_normal: np.ndarray | None = None, prior_weight: float = 0.0
) -> Plane:
    """The plane minimising mean squared distance, optionally regularised toward a normal.

    Minimises n^T C n + lambda (1 - (n . p)^2) over unit n, C the points' covariance and p the
    prior normal, with lambda = prior_weight x (smallest in-plane variance of C): the tilt of
    the fit from p shrinks to about 1 / (1 + prior_weight) of the plain fit's. The minimiser
    is the eigenvector of C - lambda p p^T with the smallest eigenvalue, oriented like p.

    Args:
        points: [N, 3], N >= 3.
        prior_normal: [3] or None.
        prior_weight: >= 0; 0 (or no prior) is plain least squares.
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) < 3:
        raise ValueError(f"need [N >= 3, 3] points, got {x.shape}")
    centroid = x.mean(axis=0)
    centred = x - centroid
    cov = centred.T @ centred / len(x)
    matrix = cov
    if prior_normal is not None and prior_weight > 0:
        p = np.asarray(prior_normal, dtype=np.float64)
        p = p / np.linalg.norm(p)
        in_plane_variance = np.linalg.eigvalsh(cov)[1]
        matrix = cov - prior_weight * in_plane_variance * np.outer(p, p)
    normal = np.linalg.eigh(matrix)[1][:, 0]
    plane = Plane(normal=normal, offset=float(normal @ centroid), centroid=centroid)
    return plane.oriented(prior_normal) if prior_normal is not None else plane


def _hypotheses(points: np.ndarray, trials: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    picks = rng.integers(0, len(points), size=(trials, 3))
    picks = picks[(picks[:, 0] != picks[:, 1]) & (picks[:, 1] != picks[:, 2]) & (picks[:, 0] != picks[:, 2])]
    a, b, c = points[picks[:, 0]], points[picks[:, 1]], points[picks[:, 2]]
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1)
    good = length > 1e-12
    normals = normals[good] / length[good, None]
    return normals, np.einsum("ij,ij->i", normals, a[good])


def ransac_plane(
    points: np.ndarray,
    *,
    residual: float,
    trials: int,
    seed: int,
    prior_normal: np.ndarray | None = None,
    prior_weight: float = 0.0,
    refit_rounds: int = 2,
    score_points: int = 4096,
    chunk: int = 64,
) -> RansacResult:
    """Fit a plane robustly.

    Each trial draws three points; the hypothesis with the most points within `residual`
    wins (ties: the smaller sum of truncated squared residuals, MSAC), counted on a seeded
    sample of at most `score_points` points. Its inliers among all points are refitted by
    `least_squares_plane` (with the prior), inliers recollected within `residual` and
    refitted, `refit_rounds` times.

    Args:
        points: [N, 3], N >= 3.
        residual: inlier distance, in the points' units.
        trials: hypotheses drawn.
        seed: the same points and seed give the same plane.
        prior_normal, prior_weight: see `least_squares_plane`.
        refit_rounds: refit/recollect rounds, >= 1.
        score_points: hypotheses are scored on at most this many points.
        chunk: hypotheses scored at once (memory: chunk x score_points).
    Returns:
        RansacResult (normal oriented like `prior_normal` when given).
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) < 3:
        raise ValueError(f"need [N >= 3, 3] points, got {x.shape}")
    rng = np.random.default_rng(seed)
    normals, offsets = _hypotheses(x, trials, rng)
    if len(normals) == 0:
        plane = least_squares_plane(x, prior_normal, prior_weight)
        return RansacResult(plane=plane, inliers=np.abs(plane.distances(x)) <= residual)
    scored = x if len(x) <= score_points else x[rng.choice(len(x), score_points, replace=False)]
    counts, costs = [], []
    for start in range(0, len(normals), chunk):
        d = np.abs(scored @ normals[start : start + chunk].T - offsets[start : start + chunk])
        counts.append((d <= residual).sum(axis=0))
        costs.append((np.minimum(d, residual) ** 2).sum(axis=0))
    # Most inliers first, then the lowest cost, then the earliest hypothesis.
    best = int(np.lexsort((np.concatenate(costs), -np.concatenate(counts)))[0])
    n, off = normals[best], offsets[best]
    inliers = np.abs(x @ n - off) <= residual
    plane = Plane(normal=n, offset=float(off), centroid=x[inliers].mean(axis=0))
    for _ in range(refit_rounds):
        if inliers.sum() < 3:
            break
        plane = least_squares_plane(x[inliers], prior_normal, prior_weight)
        inliers = np.abs(plane.distances(x)) <= residual
    if prior_normal is not None:
        plane = plane.oriented(prior_normal)
    return RansacResult(plane=plane, inliers=inliers)
