"""The scene's up direction and its scale, for scenes whose world frame is arbitrary.

SfM leaves the world frame where the first camera happened to be and the unit at whatever the
first baseline was. Later stages need "up" (floor and ceiling planes, gravity-aligned views)
and thresholds in metres: `scale_threshold(metres, frame)` turns a metre value into scene
units. Metric scenes (scene.json `"scale": "metres"`) use a factor of 1.

The up direction is the normal of the dominant horizontal plane of the sparse points (the
floor, a table or the ceiling), found by RANSAC among planes within `max_floor_tilt_degrees`
of the mean camera up, and signed to agree with it. The cameras' mean up (their -y axis) is
the fallback when no such plane holds enough points.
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

from g4splat.poses.config import SceneFrameConfig

SCENE_FRAME_FILE = Path("work") / "poses" / "scene_frame.json"
"""Where the poses stage stores the frame, relative to the job folder."""
_RANSAC_CHUNK = 64
_RANSAC_MAX_POINTS = 20_000


class UpSource(str, Enum):
    SCENE_METADATA = "scene.json"
    FLOOR_PLANE = "floor_plane"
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
        plane_fraction: share of the points on the plane that gave `up` (0 for other sources).
    """

    up: np.ndarray
    units_per_metre: float
    up_source: UpSource
    scale_source: ScaleSource
    median_depth: float
    camera_extent: float
    plane_fraction: float = 0.0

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


def fit_horizontal_plane(
    points: np.ndarray,
    up_hint: np.ndarray,
    *,
    threshold: float,
    max_tilt_degrees: float,
    iterations: int,
    rng: np.random.Generator,
) -> Plane | None:
    """The plane with most inliers among those within `max_tilt_degrees` of `up_hint` (RANSAC),
    refined by least squares on its inliers; the normal is signed to agree with `up_hint`.

    Args:
        points: [N, 3]; up_hint: [3] unit vector; threshold: inlier distance (scene units);
        iterations: hypotheses tried; rng: seeds the sampling.
    Returns:
        The plane with `inliers` over all N points, or None when no hypothesis qualifies.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 3:
        return None
    scored = pts if len(pts) <= _RANSAC_MAX_POINTS else pts[rng.choice(len(pts), _RANSAC_MAX_POINTS, replace=False)]
    min_cos = np.cos(np.radians(max_tilt_degrees))
    best_count, best = 0, None
    for start in range(0, iterations, _RANSAC_CHUNK):
        m = min(_RANSAC_CHUNK, iterations - start)
        a, b, c = (pts[rng.integers(0, len(pts), m)] for _ in range(3))
        normals = np.cross(b - a, c - a)
        norms = np.linalg.norm(normals, axis=1)
        ok = norms > 1e-12
        normals[ok] /= norms[ok, None]
        ok &= np.abs(normals @ up_hint) >= min_cos
        if not ok.any():
            continue
        normals, offsets = normals[ok], np.einsum("ij,ij->i", normals[ok], a[ok])
        counts = (np.abs(scored @ normals.T - offsets) < threshold).sum(axis=0)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best = int(counts[k]), (normals[k], offsets[k])
    if best is None:
        return None
    normal, offset = best
    inliers = np.abs(pts @ normal - offset) < threshold
    centroid = pts[inliers].mean(axis=0)
    refined = np.linalg.svd(pts[inliers] - centroid, full_matrices=False)[2][2]
    if np.abs(refined @ up_hint) >= min_cos:
        normal, offset = refined, float(refined @ centroid)
        inliers = np.abs(pts @ normal - offset) < threshold
    if normal @ up_hint < 0:
        normal, offset = -normal, -offset
    return Plane(normal=normal, offset=float(offset), inliers=inliers)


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
    plane = None
    if len(pts) >= 3 and depth > 0:
        plane = fit_horizontal_plane(
            pts,
            hint,
            threshold=config.plane_inlier_ratio * depth,
            max_tilt_degrees=config.max_floor_tilt_degrees,
            iterations=config.ransac_iterations,
            rng=np.random.default_rng(seed),
        )
    if plane is not None and plane.inliers.mean() >= config.min_floor_fraction:
        return SceneFrame(up=plane.normal, up_source=UpSource.FLOOR_PLANE, plane_fraction=float(plane.inliers.mean()), **common)
    return SceneFrame(up=hint, up_source=UpSource.CAMERA_UP, **common)
