"""Comparing two sets of camera poses up to a similarity (SfM fixes neither frame nor unit)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np


@dataclass(frozen=True)
class Similarity:
    """x -> scale * R @ x + t."""

    scale: float
    R: np.ndarray
    t: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """[N, 3] points mapped."""
        return self.scale * np.asarray(points, dtype=np.float64) @ self.R.T + self.t


def umeyama(source: np.ndarray, target: np.ndarray) -> Similarity:
    """The least-squares similarity taking `source` onto `target` (Umeyama, PAMI 1991).

    Args:
        source, target: [N, 3] corresponding points, N >= 3, not all collinear.
    """
    src = np.asarray(source, dtype=np.float64)
    dst = np.asarray(target, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"need two [N, 3] arrays with N >= 3, got {src.shape} and {dst.shape}")
    mu_src, mu_dst = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_src, dst - mu_dst
    U, S, Vt = np.linalg.svd(b.T @ a / len(src))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    R = U @ D @ Vt
    variance = (a**2).sum(axis=1).mean()
    scale = float(np.trace(np.diag(S) @ D) / variance)
    return Similarity(scale=scale, R=R, t=mu_dst - scale * R @ mu_src)


def rotation_angle_degrees(R: np.ndarray) -> np.ndarray:
    """Angle of rotation matrices [..., 3, 3], degrees."""
    trace = np.trace(np.asarray(R, dtype=np.float64), axis1=-2, axis2=-1)
    return np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))


@dataclass(frozen=True)
class PoseErrors:
    """Errors of estimated cameras against reference ones after a similarity alignment.

    Attributes:
        center: [N] camera centre distances, reference units.
        rotation_degrees: [N] angle between aligned estimated and reference orientations.
        alignment: estimated frame -> reference frame.
    """

    center: np.ndarray
    rotation_degrees: np.ndarray
    alignment: Similarity


class RotationFrom(str, Enum):
    """What fixes the rotation of the alignment.

    CENTERS: Umeyama on the camera centres alone (ill-conditioned when the centres lie close
    to a line or a plane, as on a walk at constant height). ORIENTATIONS: the rotation that best
    maps the estimated camera orientations onto the reference ones (chordal mean), then scale
    and translation from the centres.
    """

    CENTERS = "centers"
    ORIENTATIONS = "orientations"


def _centers(w2c: np.ndarray) -> np.ndarray:
    return -np.einsum("nji,nj->ni", w2c[:, :3, :3], w2c[:, :3, 3])


def _orientation_similarity(est: np.ndarray, ref: np.ndarray) -> Similarity:
    # Aligned world-to-camera rotations are R_est @ S^T; S = mean of R_ref^T R_est, on SO(3).
    U, _, Vt = np.linalg.svd(np.einsum("nji,njk->ik", ref[:, :3, :3], est[:, :3, :3]))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt))
    R = U @ D @ Vt
    a, b = _centers(est), _centers(ref)
    a0, b0 = a - a.mean(axis=0), b - b.mean(axis=0)
    scale = float(np.einsum("ij,ij->", a0 @ R.T, b0) / (a0**2).sum())
    return Similarity(scale=scale, R=R, t=b.mean(axis=0) - scale * R @ a.mean(axis=0))


def pose_errors(
    estimated_w2c: np.ndarray, reference_w2c: np.ndarray, rotation_from: RotationFrom = RotationFrom.CENTERS
) -> PoseErrors:
    """Align the estimated cameras to the reference ones by a similarity, then compare.

    Args:
        estimated_w2c, reference_w2c: [N, 4, 4] world-to-camera transforms of the same cameras,
            N >= 3.
        rotation_from: how the alignment's rotation is found (see `RotationFrom`).
    """
    est, ref = np.asarray(estimated_w2c, dtype=np.float64), np.asarray(reference_w2c, dtype=np.float64)
    centers_est, centers_ref = _centers(est), _centers(ref)
    if rotation_from is RotationFrom.CENTERS:
        sim = umeyama(centers_est, centers_ref)
    else:
        sim = _orientation_similarity(est, ref)
    # An aligned camera's world-to-camera rotation is R_est @ sim.R^T.
    relative = ref[:, :3, :3] @ np.swapaxes(est[:, :3, :3] @ sim.R.T, -1, -2)
    return PoseErrors(
        center=np.linalg.norm(sim.apply(centers_est) - centers_ref, axis=1),
        rotation_degrees=rotation_angle_degrees(relative),
        alignment=sim,
    )
