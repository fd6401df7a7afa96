"""The scene's up direction and its scale, for scenes whose world frame is arbitrary.

SfM leaves the world frame where the first camera happened to be and the unit at whatever the
first baseline was. Later stages need "up" (floor and ceiling planes, gravity-aligned views)
and thresholds in metres: `scale_threshold(metres, frame)` turns a metre value into scene
units. Metric scenes (scene.json `"scale": "metres"`) use a factor of 1.

The up direction comes from the dominant planes of the sparse points (sequential RANSAC):
parallel to the normals of horizontal ones (the floor, table tops, the ceiling) and
perpendicular to those of vertical ones (walls), horizontal and vertical judged against the
cameras' mean up (their -y axis), which also gives the sign. Walls matter: on a sparse capture
the floor often holds few features, and periodic wallpaper lines up features in rows that a
single tilted plane can collect by chance; the walls' own planes are large and unambiguous.
The mean camera up is the fallback when no plane is large enough.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.camera import Camera

from g4splat.job.layout import SCENE_FRAME_FILE
from g4splat.poses.config import SceneFrameConfig

"""Where the poses stage stores the frame, relative to the job folder."""
_RANSAC_CHUNK = 64
_RANSAC_MAX_POINTS = 20_000


class UpSource(str, Enum):
    SCENE_METADATA = "scene.json"
    PLANES = "planes"
    CAMERA_UP = "camera_up"


class ScaleSource(str, Enum):
    METRIC = "metric"
    MEDIAN_DEPTH = "median_depth"


@dataclass(frozen=True)
class SceneFrame:
    """Up direction and scale of a scene.

    Attributes:
        up: [3] unit vector, world coordinates.
        units_per_metre: scene units in one metre (1.0 for metric scenes, else estimated).
        up_source, scale_source: where each came from.
        median_depth: median camera-to-point z distance, scene units (0 without points).
        camera_extent: diameter of the camera centres' bounding sphere about their mean,
            scene units.
        plane_fraction: share of the points on the dominant planes (0 unless from planes).
        planes: how many horizontal or vertical planes gave `up` (0 unless from planes).
    """

    up: np.ndarray
    units_per_metre: float
    up_source: UpSource
    scale_source: ScaleSource
    median_depth: float
    camera_extent: float
    plane_fraction: float = 0.0
    planes: int = 0

    @property
    def metric(self) -> bool:
        return self.scale_source is ScaleSource.METRIC

    def to_json(self) -> dict[str, Any]:
        return {
            "up": [float(v) for v in self.up],
            "units_per_metre": self.units_per_metre,
            "metric": self.metric,
            "up_source": self.up_source.value,
            "scale_source": self.scale_source.value,
            "median_depth": self.median_depth,
            "camera_extent": self.camera_extent,
            "plane_fraction": self.plane_fraction,
            "planes": self.planes,
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> SceneFrame:
        return cls(
            up=np.asarray(doc["up"], dtype=np.float64),
            units_per_metre=float(doc["units_per_metre"]),
            up_source=UpSource(doc["up_source"]),
            scale_source=ScaleSource(doc["scale_source"]),
            median_depth=float(doc["median_depth"]),
            camera_extent=float(doc["camera_extent"]),
            plane_fraction=float(doc.get("plane_fraction", 0.0)),
            planes=int(doc.get("planes", 0)),
        )

    def save(self, out_dir: Path) -> Path:
        return atomic_write_json(Path(out_dir) / SCENE_FRAME_FILE, self.to_json())

    @classmethod
    def load(cls, out_dir: Path) -> SceneFrame:
        path = Path(out_dir) / SCENE_FRAME_FILE
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing: the poses stage has not run")
        return cls.from_json(json.loads(path.read_text()))


def scale_threshold(metres: float, frame: SceneFrame) -> float:
    """A distance given in metres, in the scene's units."""
    return float(metres) * frame.units_per_metre


@dataclass(frozen=True)
class Plane:
    """Points x with normal . x = offset; `inliers` [N] bool over the points it was fitted to."""

    normal: np.ndarray
    offset: float
    inliers: np.ndarray


def mean_camera_up(cameras: Sequence[Camera]) -> np.ndarray:
    """[3] unit mean of the cameras' up axes (-y of OpenCV cameras) in world coordinates."""
    ups = -np.stack([c.R[1] for c in cameras])
    mean = ups.mean(axis=0)
    norm = np.linalg.norm(mean)
    if norm < 1e-9:
        raise ValueError("the cameras' up axes cancel out; no common up direction")
    return mean / norm


def camera_extent(cameras: Sequence[Camera]) -> float:
    centers = np.stack([c.center for c in cameras])
    return float(2.0 * np.linalg.norm(centers - centers.mean(axis=0), axis=1).max())


def median_view_depth(points: np.ndarray, cameras: Sequence[Camera]) -> float:
    """Median over cameras of the median z-depth of the points each camera sees.

    Args:
        points: [N, 3] world points; cameras: the views.
    Returns:
        Scene units; 0.0 when no camera sees any point (in front, inside the image).
    """
    per_camera = []
    for cam in cameras:
        uv, z = cam.project(points)
        with np.errstate(invalid="ignore"):
            seen = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
        if seen.any():
            per_camera.append(float(np.median(z[seen])))
    return float(np.median(per_camera)) if per_camera else 0.0


def fit_plane(points: np.ndarray, threshold: float, iterations: int, rng: np.random.Generator) -> Plane | None:
    """The plane with most inliers among `iterations` random 3-point hypotheses (RANSAC),
    refined by least squares on its inliers.

    Args:
        points: [N, 3]; threshold: inlier distance (scene units); rng: seeds the sampling.
    Returns:
        The plane with `inliers` over all N points, or None with fewer than 3 points.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 3:
        return None
    scored = pts if len(pts) <= _RANSAC_MAX_POINTS else pts[rng.choice(len(pts), _RANSAC_MAX_POINTS, replace=False)]
    best_count, best = 0, None
    for start in range(0, iterations, _RANSAC_CHUNK):
        m = min(_RANSAC_CHUNK, iterations - start)
        a, b, c = (pts[rng.integers(0, len(pts), m)] for _ in range(3))
        normals = np.cross(b - a, c - a)
        norms = np.linalg.norm(normals, axis=1)
        ok = norms > 1e-12
        if not ok.any():
            continue
        normals = normals[ok] / norms[ok, None]
        offsets = np.einsum("ij,ij->i", normals, a[ok])
        counts = (np.abs(scored @ normals.T - offsets) < threshold).sum(axis=0)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best = int(counts[k]), (normals[k], float(offsets[k]))
    if best is None:
        return None
    normal, offset = best
    inliers = np.abs(pts @ normal - offset) < threshold
    centroid = pts[inliers].mean(axis=0)
    normal = np.linalg.svd(pts[inliers] - centroid, full_matrices=False)[2][2]
    offset = float(normal @ centroid)
    return Plane(normal=normal, offset=offset, inliers=np.abs(pts @ normal - offset) < threshold)


def dominant_planes(
    points: np.ndarray,
    *,
    threshold: float,
    iterations: int,
    max_planes: int,
    min_inliers: int,
    rng: np.random.Generator,
) -> list[Plane]:
    """Up to `max_planes` planes, largest first, each found by `fit_plane` among the points the
    previous ones left; a plane with fewer than `min_inliers` inliers ends the search.

    Returns:
        Planes whose `inliers` index all N points (disjoint between planes).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    free = np.ones(len(pts), dtype=bool)
    planes: list[Plane] = []
    while len(planes) < max_planes and free.sum() >= max(min_inliers, 3):
        plane = fit_plane(pts[free], threshold, iterations, rng)
        if plane is None or plane.inliers.sum() < min_inliers:
            break
        inliers = np.zeros(len(pts), dtype=bool)
        inliers[np.flatnonzero(free)[plane.inliers]] = True
        planes.append(Plane(normal=plane.normal, offset=plane.offset, inliers=inliers))
        free &= ~inliers
    return planes


def up_from_planes(
    planes: Sequence[Plane], hint: np.ndarray, *, max_tilt_degrees: float, hint_weight: float
) -> tuple[np.ndarray, int] | None:
    """The up direction that indoor planes agree on: parallel to horizontal planes' normals
    (floor, table tops, ceiling: within `max_tilt_degrees` of `hint`) and perpendicular to
    vertical planes' (walls: within `max_tilt_degrees` of perpendicular to `hint`).

    Maximises u^T (sum_h w_h n_h n_h^T - sum_v w_v n_v n_v^T + hint_weight W hint hint^T) u over
    unit u, with w the planes' inlier counts and W their sum: the small `hint` term only
    settles what the planes leave free (a single wall fixes one direction of tilt, not both).

    Returns:
        (up [3] signed to agree with `hint`, number of planes used), or None when no plane is
        horizontal or vertical.
    """
    limit = np.sin(np.radians(max_tilt_degrees))
    M = np.zeros((3, 3))
    used = 0
    for plane in planes:
        n, w = plane.normal, float(plane.inliers.sum())
        along = abs(float(n @ hint))
        if np.sqrt(max(0.0, 1.0 - along**2)) <= limit:
            M += w * np.outer(n, n)
        elif along <= limit:
            M -= w * np.outer(n, n)
        else:
            continue
        used += 1
    if not used:
        return None
    total = float(sum(p.inliers.sum() for p in planes))
    M += hint_weight * total * np.outer(hint, hint)
    up = np.linalg.eigh(M)[1][:, -1]
    return (up if up @ hint >= 0 else -up), used


def estimate_scene_frame(
    cameras: Sequence[Camera],
    points: np.ndarray,
    config: SceneFrameConfig,
    *,
    metadata: Mapping[str, Any] | None = None,
    seed: int = 0,
) -> SceneFrame:
    """Up direction and scale of a scene from its cameras and sparse points.

    Args:
        cameras: at least one camera.
        points: [N, 3] sparse world points (may be empty).
        config: RANSAC and scale settings.
        metadata: scene.json; `"scale": "metres"` makes the scene metric, `"up": [x, y, z]`
            gives the up direction outright.
        seed: seeds RANSAC.
    """
    metadata = metadata or {}
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    depth = median_view_depth(pts, cameras) if len(pts) else 0.0
    extent = camera_extent(cameras)
    if str(metadata.get("scale", "")).lower() in ("metres", "meters", "metre", "meter", "m"):
        units, scale_source = 1.0, ScaleSource.METRIC
    else:
        reference = depth if depth > 0 else extent
        units = reference / config.typical_depth_m if reference > 0 else 1.0
        scale_source = ScaleSource.MEDIAN_DEPTH
    common = {"units_per_metre": units, "scale_source": scale_source, "median_depth": depth, "camera_extent": extent}
    if metadata.get("up") is not None:
        up = np.asarray(metadata["up"], dtype=np.float64)
        return SceneFrame(up=up / np.linalg.norm(up), up_source=UpSource.SCENE_METADATA, **common)
    hint = mean_camera_up(cameras)
    if len(pts) < 3 or depth <= 0:
        return SceneFrame(up=hint, up_source=UpSource.CAMERA_UP, **common)
    planes = dominant_planes(
        pts,
        threshold=config.plane_inlier_ratio * depth,
        iterations=config.ransac_iterations,
        max_planes=config.max_planes,
        min_inliers=max(3, int(np.ceil(config.min_plane_fraction * len(pts)))),
        rng=np.random.default_rng(seed),
    )
    found = up_from_planes(planes, hint, max_tilt_degrees=config.max_tilt_degrees, hint_weight=config.camera_up_weight)
    if found is None:
        return SceneFrame(up=hint, up_source=UpSource.CAMERA_UP, **common)
    on_planes = float(np.mean(np.any([p.inliers for p in planes], axis=0)))
    return SceneFrame(up=found[0], up_source=UpSource.PLANES, plane_fraction=on_planes, planes=found[1], **common)
