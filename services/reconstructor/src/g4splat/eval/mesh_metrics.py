"""Surface metrics between two point sets: distances, F-score, normal consistency.

Definitions matched (from the released evaluation code of Atlas / MonoSDF, which G4Splat's
tables follow, and of Occupancy Networks for normals):

- Accuracy = mean distance from each predicted point to its nearest ground-truth point;
  Completeness = mean distance from each ground-truth point to its nearest predicted point;
  Chamfer distance = (Accuracy + Completeness) / 2.
- Precision = fraction of predicted points with nearest-gt distance strictly below the threshold;
  Recall = the same from ground truth to prediction; F-score = 2 P R / (P + R), 0 when both are 0.
- Normal accuracy = mean |cos| between the normal of each predicted point and the normal of its
  nearest ground-truth point; Normal completeness = the same from ground truth to prediction;
  Normal consistency = their mean. The absolute value makes the metric blind to orientation,
  since reconstructed meshes are not consistently oriented.
- Ours, beside them: normal accuracy (completeness) *near* = the same mean over the points
  whose nearest neighbour is within the F-score threshold. Every point the other surface does
  not reach scores an unrelated normal in the means above, so they mix where the surface is
  with how it is shaped; the near ones say whether the surface is flat where it is right (a
  crumpled wall in the right place scores low here, a misplaced flat one is left out).
- Ours too: area outside the room = the share of the predicted mesh's area whose triangles'
  centroids lie outside the ground truth's axis-aligned bounding box grown by a margin
  (floaters and surfaces fused behind the walls, which Chamfer averages away).

Distances are reported in cm, precision / recall / F-score in percent; inputs are in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

_M_TO_CM = 100.0


@dataclass(frozen=True)
class NearestNeighbours:
    """For each query point, its nearest reference point.

    Attributes:
        distance: [N] Euclidean distance, in the units of the points.
        index: [N] index into the reference points.
    """

    distance: np.ndarray
    index: np.ndarray


@dataclass(frozen=True)
class DistanceMetrics:
    """Distance metrics between a predicted and a ground-truth surface.

    Attributes:
        accuracy_cm: mean prediction-to-gt distance.
        completeness_cm: mean gt-to-prediction distance.
        chamfer_cm: mean of the two.
        precision_pct, recall_pct, fscore_pct: at `threshold_cm`, in percent.
        threshold_cm: the F-score threshold.
        pred_points, gt_points: how many points each side had.
    """

    accuracy_cm: float
    completeness_cm: float
    chamfer_cm: float
    precision_pct: float
    recall_pct: float
    fscore_pct: float
    threshold_cm: float
    pred_points: int
    gt_points: int


@dataclass(frozen=True)
class NormalMetrics:
    """Normal agreement between a predicted and a ground-truth surface, each in [0, 1].

    Attributes:
        normal_accuracy: mean |cos| from prediction to its nearest gt point.
        normal_completeness: mean |cos| from gt to its nearest predicted point.
        normal_consistency: mean of the two.
        pred_points, gt_points: how many oriented points each side had.
        normal_accuracy_near, normal_completeness_near: the same means over the points within
            the threshold of the other surface; None without a threshold or without such points.
    """

    normal_accuracy: float
    normal_completeness: float
    normal_consistency: float
    pred_points: int
    gt_points: int
    normal_accuracy_near: float | None = None
    normal_completeness_near: float | None = None


def _as_points(points: np.ndarray, name: str) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name} must be [N, 3], got {points.shape}")
    if len(points) == 0:
        raise ValueError(f"{name} is empty")
    return points


def nearest_neighbours(query: np.ndarray, reference: np.ndarray) -> NearestNeighbours:
    """Nearest reference point of every query point, with a KD-tree (O(N log M)).

    Args:
        query: [N, 3] points.
        reference: [M, 3] points, M >= 1.
    Returns:
        NearestNeighbours with [N] distances and [N] indices into `reference`.
    """
    query = _as_points(query, "query")
    reference = _as_points(reference, "reference")
    # Sliding-midpoint splits (not median ones): with median splits, queries far from every
    # reference point (the unreconstructed parts of a room) took 2 ms each, minutes per metric.
    tree = cKDTree(reference, balanced_tree=False, compact_nodes=False)
    distance, index = tree.query(query, k=1, workers=-1)
    return NearestNeighbours(distance=distance, index=index.astype(np.int64))


def nearest_neighbours_brute_force(query: np.ndarray, reference: np.ndarray) -> NearestNeighbours:
    """The slow, obviously correct twin of `nearest_neighbours` (O(N M) memory in chunks)."""
    query = _as_points(query, "query")
    reference = _as_points(reference, "reference")
    distances, indices = [], []
    for start in range(0, len(query), 1024):
        block = query[start : start + 1024]
        squared = ((block[:, None, :] - reference[None, :, :]) ** 2).sum(axis=-1)
        nearest = squared.argmin(axis=1)
        indices.append(nearest)
        distances.append(np.sqrt(squared[np.arange(len(block)), nearest]))
    return NearestNeighbours(distance=np.concatenate(distances), index=np.concatenate(indices))


def _fscore(precision: float, recall: float) -> float:
    if precision + recall == 0.0:
        return 0.0
    return 2.0 * precision * recall / (precision + recall)


def distance_metrics(
    pred_points: np.ndarray, gt_points: np.ndarray, threshold_m: float = 0.05
) -> DistanceMetrics:
    """Accuracy, completeness, Chamfer distance and F-score between two point sets.

    Args:
        pred_points: [N, 3] points on the predicted surface, metres.
        gt_points: [M, 3] points on the ground-truth surface, metres.
        threshold_m: F-score distance threshold in metres (default 5 cm, as in G4Splat).
    Returns:
        DistanceMetrics in cm and percent.
    """
    return distance_metrics_from_neighbours(
        nearest_neighbours(pred_points, gt_points),
        nearest_neighbours(gt_points, pred_points),
        threshold_m,
    )


def distance_metrics_from_neighbours(
    pred_to_gt: NearestNeighbours, gt_to_pred: NearestNeighbours, threshold_m: float = 0.05
) -> DistanceMetrics:
    """`distance_metrics` from neighbours already found (distances in metres)."""
    if threshold_m <= 0:
        raise ValueError(f"threshold_m must be positive, got {threshold_m}")
    to_gt, to_pred = pred_to_gt.distance, gt_to_pred.distance
    accuracy = float(to_gt.mean())
    completeness = float(to_pred.mean())
    precision = float((to_gt < threshold_m).mean())
    recall = float((to_pred < threshold_m).mean())
    return DistanceMetrics(
        accuracy_cm=accuracy * _M_TO_CM,
        completeness_cm=completeness * _M_TO_CM,
        chamfer_cm=0.5 * (accuracy + completeness) * _M_TO_CM,
        precision_pct=100.0 * precision,
        recall_pct=100.0 * recall,
        fscore_pct=100.0 * _fscore(precision, recall),
        threshold_cm=threshold_m * _M_TO_CM,
        pred_points=len(to_gt),
        gt_points=len(to_pred),
    )


def _unit(normals: np.ndarray, name: str, count: int) -> np.ndarray:
    normals = np.asarray(normals, dtype=np.float64)
    if normals.shape != (count, 3):
        raise ValueError(f"{name} must be [{count}, 3], got {normals.shape}")
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    if np.any(length == 0):
        raise ValueError(f"{name} has zero-length normals")
    return normals / length


def normal_metrics(
    pred_points: np.ndarray,
    pred_normals: np.ndarray,
    gt_points: np.ndarray,
    gt_normals: np.ndarray,
    threshold_m: float | None = None,
) -> NormalMetrics:
    """Normal accuracy, completeness and consistency between two oriented point sets.

    Args:
        pred_points: [N, 3] predicted surface points.
        pred_normals: [N, 3] their normals (any length but zero, any orientation).
        gt_points: [M, 3] ground-truth surface points.
        gt_normals: [M, 3] their normals.
        threshold_m: distance that makes a point "near" the other surface (the F-score's);
            None leaves the near metrics out.
    Returns:
        NormalMetrics, each value in [0, 1].
    """
    return normal_metrics_from_neighbours(
        pred_normals,
        gt_normals,
        nearest_neighbours(pred_points, gt_points),
        nearest_neighbours(gt_points, pred_points),
        threshold_m,
    )


def normal_metrics_from_neighbours(
    pred_normals: np.ndarray,
    gt_normals: np.ndarray,
    pred_to_gt: NearestNeighbours,
    gt_to_pred: NearestNeighbours,
    threshold_m: float | None = None,
) -> NormalMetrics:
    """`normal_metrics` from neighbours already found: [N, 3] and [M, 3] normals, the
    neighbours of the N predicted and of the M ground-truth points."""
    pred_normals = _unit(pred_normals, "pred_normals", len(pred_to_gt.index))
    gt_normals = _unit(gt_normals, "gt_normals", len(gt_to_pred.index))
    if len(pred_to_gt.index) and pred_to_gt.index.max() >= len(gt_normals):
        raise ValueError("pred_to_gt indexes past the ground-truth normals")
    if len(gt_to_pred.index) and gt_to_pred.index.max() >= len(pred_normals):
        raise ValueError("gt_to_pred indexes past the predicted normals")
    if threshold_m is not None and threshold_m <= 0:
        raise ValueError(f"threshold_m must be positive, got {threshold_m}")
    to_gt = np.abs((pred_normals * gt_normals[pred_to_gt.index]).sum(axis=1))
    to_pred = np.abs((gt_normals * pred_normals[gt_to_pred.index]).sum(axis=1))
    accuracy, completeness = float(to_gt.mean()), float(to_pred.mean())
    return NormalMetrics(
        normal_accuracy=accuracy,
        normal_completeness=completeness,
        normal_consistency=0.5 * (accuracy + completeness),
        pred_points=len(pred_normals),
        gt_points=len(gt_normals),
        normal_accuracy_near=_mean_near(to_gt, pred_to_gt.distance, threshold_m),
        normal_completeness_near=_mean_near(to_pred, gt_to_pred.distance, threshold_m),
    )


def _mean_near(cosines: np.ndarray, distances: np.ndarray, threshold_m: float | None) -> float | None:
    if threshold_m is None:
        return None
    near = distances < threshold_m
    return float(cosines[near].mean()) if near.any() else None


def area_outside_box(vertices: np.ndarray, triangles: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float) -> float:
    """Percent of the mesh's area whose triangle centroids lie outside [lo - margin, hi + margin].

    Args:
        vertices: [V, 3]; triangles: [T, 3] int vertex indices; lo, hi: [3] box corners.
        margin: how far beyond the box a centroid still counts as inside, same unit.
    Returns:
        percent in [0, 100]; 0 for a mesh without area.
    """
    corners = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    centroids = corners.mean(axis=1)
    outside = np.any((centroids < np.asarray(lo) - margin) | (centroids > np.asarray(hi) + margin), axis=1)
    total = float(areas.sum())
    return 100.0 * float(areas[outside].sum()) / total if total > 0 else 0.0
