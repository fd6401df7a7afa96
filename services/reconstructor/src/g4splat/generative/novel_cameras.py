"""Candidate novel cameras: plane-aware ones (G4Splat) and an elliptical path (GenFusion).

G4Splat (Sec. 3.3) places one camera per large global plane: among positions in space the
training views observed, the one that sees most of the plane, head-on and close. The
elliptical path adds views around the scene centre as GenFusion does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.generative.config import CameraObjective, GenerativeConfig
from g4splat.generative.visibility_grid import VisibilityGrid

# Beyond this |cos| between the view direction and up, the up vector cannot fix the roll.
_PARALLEL_COS = 0.99


@dataclass(frozen=True)
class PlaneTarget:
    """A global plane to look at.

    Attributes:
        plane_id: the global plane's id (names the camera).
        normal: [3] unit normal.
        offset: d in n . x = d.
        centroid: [3] point on the plane the camera looks at.
        points: [M, 3] the plane's member points (world).
    """

    plane_id: int
    normal: np.ndarray
    offset: float
    centroid: np.ndarray
    points: np.ndarray

    def __post_init__(self) -> None:
        normal = np.asarray(self.normal, dtype=np.float64).reshape(-1)
        points = np.asarray(self.points, dtype=np.float64)
        if normal.shape != (3,) or np.linalg.norm(normal) == 0:
            raise ValueError(f"normal must be a non-zero [3], got {self.normal!r}")
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f"points must be [M, 3], got {points.shape}")
        object.__setattr__(self, "normal", normal / np.linalg.norm(normal))
        object.__setattr__(self, "centroid", np.asarray(self.centroid, dtype=np.float64).reshape(3))
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "offset", float(self.offset))


def camera_up(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The up vector to build a view along `forward` ([N, 3] unit) with, [N, 3].

    The scene's `up` where it is not nearly parallel to the view; otherwise the world axis
    least aligned with the view, so that looking straight down still gets a definite roll.
    """
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    f = np.atleast_2d(forward)
    fallback = np.eye(3)[np.argmin(np.abs(f), axis=1)]
    parallel = np.abs(f @ up) > _PARALLEL_COS
    return np.where(parallel[:, None], fallback, up[None, :])


def score_positions(
    target: PlaneTarget,
    positions: np.ndarray,
    up: np.ndarray,
    K: np.ndarray,
    width: int,
    height: int,
    objective: CameraObjective,
    scene_scale: float,
    *,
    chunk_elements: int = 1 << 20,
) -> np.ndarray:
    """Score cameras at `positions` ([C, 3]) that look at the plane's centroid.

    PAPER: share of `target.points` in front and inside the image + |cos(view, normal)|
    - distance(position, plane) / scene_scale.
    REFERENCE: |cos(view, normal)| + exp(-|d - d*| / d*), d the distance to the centroid and
    d* the distance at which the plane's in-plane radius fills the narrower half field of view.

    Args:
        target: the plane; positions: [C, 3] candidate camera centres; up: [3] scene up;
        K: [3, 3] intrinsics of a `width` x `height` image; scene_scale: distance normaliser;
        chunk_elements: positions x points projected at once (bounds memory).
    Returns:
        [C] scores, -inf where a position coincides with the centroid.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if len(target.points) == 0:
        raise ValueError(f"plane {target.plane_id} has no points to score against")
    offsets = target.centroid - positions
    dist = np.linalg.norm(offsets, axis=1)
    ok = dist > 1e-9
    # A position on the centroid has no view direction; the normal stands in until it scores -inf.
    forward = np.where(ok[:, None], offsets / np.where(ok, dist, 1.0)[:, None], target.normal)
    cos = np.abs(forward @ target.normal)
    if objective is CameraObjective.PAPER:
        R = _rotations(forward, camera_up(forward, up))  # [C, 3, 3]
        share = np.zeros(len(positions))
        step = max(1, chunk_elements // max(1, len(target.points)))
        for s in range(0, len(positions), step):
            window = slice(s, s + step)
            share[window] = _share_in_view(target.points, positions[window], R[window], K, width, height)
        plane_dist = np.abs(positions @ target.normal - target.offset)
        score = share + cos - plane_dist / scene_scale
    else:
        in_plane = target.points - target.centroid
        in_plane -= np.outer(in_plane @ target.normal, target.normal)
        radius = float(np.max(np.linalg.norm(in_plane, axis=1), initial=0.0))
        half_tan = min(width / (2.0 * K[0, 0]), height / (2.0 * K[1, 1]))
        best = max(radius / half_tan, 1e-9)
        score = cos + np.exp(-np.abs(dist - best) / best)
    return np.where(ok, score, -np.inf)


def plane_cameras(
    targets: Sequence[PlaneTarget],
    grid: VisibilityGrid,
    up: np.ndarray,
    *,
    width: int,
    height: int,
    fov_degrees: float,
    config: GenerativeConfig,
    scene_scale: float,
    seed: int,
    max_score_points: int = 4096,
) -> list[Camera]:
    """One camera per large plane, at the best-scoring visible voxel centre, looking at it.

    Args:
        targets: global planes; the `config.max_planes` with the most points get a camera.
        grid: visibility grid; candidate positions are its visible voxel centres.
        up: [3] the scene's up direction (sets the roll).
        width, height, fov_degrees: image size and horizontal field of view of the cameras.
        config: max_planes, position_candidates and camera_objective are used.
        scene_scale: length that normalises the distance term (e.g. the bounds' diagonal).
        seed: seeds the subsamples of positions and of plane points.
        max_score_points: plane points scored per position (seeded subsample).
    Returns:
        Cameras named `plane_<id>`, largest plane first; planes without a usable position
        (no visible voxel) get none.
    """
    if scene_scale <= 0:
        raise ValueError(f"scene_scale must be positive, got {scene_scale}")
    K = intrinsics_from_fov(width, height, fov_degrees)
    visible = np.flatnonzero(grid.visible.reshape(-1))
    if visible.size == 0:
        return []
    ranked = sorted(targets, key=lambda t: len(t.points), reverse=True)[: config.max_planes]
    rng = np.random.default_rng(seed)
    cameras = []
    for target in ranked:
        if len(target.points) == 0:
            continue
        chosen = rng.choice(visible, size=min(visible.size, config.position_candidates), replace=False)
        positions = _index_centres(grid, chosen)
        pts = target.points
        if len(pts) > max_score_points:
            pts = pts[rng.choice(len(pts), size=max_score_points, replace=False)]
        scored = PlaneTarget(target.plane_id, target.normal, target.offset, target.centroid, pts)
        scores = score_positions(scored, positions, up, K, width, height, config.camera_objective, scene_scale)
        best = int(np.argmax(scores))
        if not np.isfinite(scores[best]):
            continue
        eye = positions[best]
        forward = (target.centroid - eye) / np.linalg.norm(target.centroid - eye)
        w2c = look_at(eye, target.centroid, camera_up(forward, up)[0])
        cameras.append(Camera(K=K, width=width, height=height, world_to_camera=w2c, name=f"plane_{target.plane_id}"))
    return cameras


def elliptical_cameras(
    centre: np.ndarray,
    half_extent: np.ndarray,
    up: np.ndarray,
    *,
    count: int,
    width: int,
    height: int,
    fov_degrees: float,
    config: GenerativeConfig,
) -> list[Camera]:
    """GenFusion's elliptical path: `count` cameras around `centre`, each looking at it.

    The ellipse lies in the plane through `centre` perpendicular to `up`. Its axes are the
    horizontal world axis least aligned with `up` (projected) and up x that axis; its
    semi-axes are `config.ellipse_scale` times the half-width of the box with half-extents
    `half_extent` along each of them.

    Args:
        centre: [3] scene centre; half_extent: [3] half-extents of the scene bounds.
        up: [3] scene up; count: number of cameras, evenly spaced in angle.
    Returns:
        Cameras named `ellipse_<i>`.
    """
    centre = np.asarray(centre, dtype=np.float64)
    half = np.abs(np.asarray(half_extent, dtype=np.float64))
    e1, e2, up_n = horizontal_basis(up)
    a = config.ellipse_scale * float(np.abs(e1) @ half)
    b = config.ellipse_scale * float(np.abs(e2) @ half)
    if count > 0 and min(a, b) <= 0:
        raise ValueError(f"the scene has no horizontal extent (half_extent={half.tolist()})")
    K = intrinsics_from_fov(width, height, fov_degrees)
    cameras = []
    for i in range(count):
        theta = 2.0 * np.pi * i / count
        eye = centre + a * np.cos(theta) * e1 + b * np.sin(theta) * e2
        w2c = look_at(eye, centre, up_n)
        cameras.append(Camera(K=K, width=width, height=height, world_to_camera=w2c, name=f"ellipse_{i:02d}"))
    return cameras


def horizontal_basis(up: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors (e1, e2, up) with e1, e2 spanning the plane perpendicular to `up`.

    e1 is the world axis least aligned with `up`, projected onto that plane; e2 = up x e1.
    """
    up = np.asarray(up, dtype=np.float64)
    norm = np.linalg.norm(up)
    if norm == 0:
        raise ValueError("up must be non-zero")
    up = up / norm
    axis = np.eye(3)[int(np.argmin(np.abs(up)))]
    e1 = axis - (axis @ up) * up
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1), up


def _share_in_view(
    points: np.ndarray, positions: np.ndarray, R: np.ndarray, K: np.ndarray, width: int, height: int
) -> np.ndarray:
    """[C] share of `points` ([M, 3]) in front of and inside the image of each camera ([C, 3], [C, 3, 3])."""
    cam = np.einsum("cij,cmj->cmi", R, points[None, :, :] - positions[:, None, :])
    z = cam[..., 2]
    front = z > 0
    pix = cam @ K.T
    safe_z = np.where(front, z, 1.0)
    u, v = pix[..., 0] / safe_z, pix[..., 1] / safe_z
    inside = front & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)
    return inside.mean(axis=1)


def _rotations(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """[C, 3, 3] world-to-camera rotations (rows right, down, forward), as `look_at` builds them."""
    right = np.cross(forward, up)
    right /= np.linalg.norm(right, axis=1, keepdims=True)
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=1)


def _index_centres(grid: VisibilityGrid, flat: np.ndarray) -> np.ndarray:
    """[N, 3] centres of the voxels with C-order flat indices `flat` ([N])."""
    idx = np.stack(np.unravel_index(flat, grid.shape), axis=1).astype(np.float64)
    return grid.origin + (idx + 0.5) * grid.voxel_size
