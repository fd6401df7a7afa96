"""What the planes stage shows: planes.json, a coloured point cloud of the planes, overlays.

    OUT/planes.json                         per global plane: normal, offset, centroid, area,
                                            inliers, members [(view, local id)], views
    OUT/work/planes/planes_points.ply       plane pixels lifted with the plane-aware depth,
                                            coloured by global plane
    OUT/work/planes/planes_points.png       those points seen from behind the central camera
    OUT/work/planes/<stem>.overlay.png      the image with its planes coloured by global plane
"""

from __future__ import annotations

import colorsys
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json, atomic_write_with
from g4splat_shared.camera import Camera
from PIL import Image

from g4splat.export.ply import write_vertex_ply
from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth
from g4splat.planes.plane_masks import PlaneMasks
from g4splat.planes.scene_planes import PlaneView, ScenePlanes

PLANES_JSON = "planes.json"
UNFITTED_COLOUR = np.array([128, 128, 128], dtype=np.uint8)
"""Planes that could not be fitted are drawn grey."""


def plane_colour(plane_id: int) -> np.ndarray:
    """[3] uint8 colour of a global plane: hues spread by the golden ratio, stable per id."""
    hue = (plane_id * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 0.95)
    return (np.array([r, g, b]) * 255 + 0.5).astype(np.uint8)


def planes_document(planes: ScenePlanes) -> dict[str, Any]:
    """The content of planes.json (units: scene units; `unit_scale` scene units per metre)."""
    return {
        "unit_scale": planes.unit_scale,
        "convention": "points x on a plane satisfy dot(normal, x) = offset; world frame of the scene",
        "planes": [
            {
                "id": p.id,
                "fitted": p.fitted,
                "normal": [round(float(v), 6) for v in p.plane.normal],
                "offset": round(float(p.plane.offset), 6),
                "centroid": [round(float(v), 6) for v in p.plane.centroid],
                "area": round(p.area, 6),
                "fit_points": p.fit_points,
                "inliers": p.inliers,
                "members": [[m.view, m.local_id] for m in p.members],
                "views": list(p.views),
            }
            for p in planes.planes
        ],
    }


def write_planes_json(out_dir: Path, planes: ScenePlanes) -> Path:
    return atomic_write_json(Path(out_dir) / PLANES_JSON, planes_document(planes))


def overlay(image: np.ndarray, masks: PlaneMasks, global_ids: Mapping[int, int], fitted: set[int]) -> np.ndarray:
    """[H, W, 3] uint8: `image` with each plane tinted by its global plane's colour (grey when
    not fitted) and plane borders darkened."""
    out = image.astype(np.float64).copy()
    for local_id in range(masks.count):
        mask = masks.mask(local_id)
        gid = global_ids.get(local_id)
        colour = plane_colour(gid) if gid is not None and gid in fitted else UNFITTED_COLOUR
        out[mask] = 0.45 * out[mask] + 0.55 * colour
    labels = masks.labels
    border = np.zeros(labels.shape, dtype=bool)
    border[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    border[1:, :] |= labels[1:, :] != labels[:-1, :]
    out[border] *= 0.3
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _save_png(path: Path, image: np.ndarray) -> Path:
    return atomic_write_with(path, lambda tmp: Image.fromarray(image).save(tmp, format="PNG"))


def write_overlays(folder: Path, views: Sequence[PlaneView], masks: Mapping[str, PlaneMasks], planes: ScenePlanes) -> list[Path]:
    fitted = {p.id for p in planes.planes if p.fitted}
    paths = []
    for view in views:
        picture = overlay(view.image, masks[view.name], planes.global_ids(view.name), fitted)
        paths.append(_save_png(Path(folder) / f"{Path(view.name).stem}.overlay.png", picture))
    return paths


def plane_points(
    views: Sequence[PlaneView],
    masks: Mapping[str, PlaneMasks],
    depths: Mapping[str, PlaneAwareDepth],
    planes: ScenePlanes,
    per_view: int = 50_000,
) -> tuple[np.ndarray, np.ndarray]:
    """(points [N, 3], colours [N, 3] uint8): every view's plane pixels lifted with its
    plane-aware depth, at most `per_view` per view, coloured by global plane."""
    xyz, rgb = [], []
    for view in views:
        depth = depths[view.name]
        ids = planes.global_ids(view.name)
        labels = masks[view.name].labels
        on_plane = depth.source == DepthSource.PLANE
        stride = max(1, int(np.ceil(np.sqrt(on_plane.sum() / per_view)))) if on_plane.any() else 1
        keep = np.zeros_like(on_plane)
        keep[::stride, ::stride] = True
        keep &= on_plane
        lifted = view.camera.unproject_depth(np.where(keep, depth.depth, 0.0).astype(np.float64))
        xyz.append(lifted[keep])
        lut = np.array([plane_colour(ids.get(i, 0)) for i in range(max(masks[view.name].count, 1))])
        rgb.append(lut[labels[keep]])
    if not xyz:
        return np.zeros((0, 3)), np.zeros((0, 3), np.uint8)
    return np.concatenate(xyz), np.concatenate(rgb).astype(np.uint8)


def write_points_ply(path: Path, points: np.ndarray, colours: np.ndarray) -> Path:
    p = points.astype(np.float32)
    return write_vertex_ply(
        path,
        {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "red": colours[:, 0], "green": colours[:, 1], "blue": colours[:, 2]},
    )


def points_preview_camera(cameras: Sequence[Camera], points: np.ndarray, width: int = 480) -> Camera:
    """The camera nearest the cameras' centroid, widened and pulled back by half the median
    point depth, so the picture shows more than any input view."""
    from g4splat.mesh.preview import preview_camera

    cam = preview_camera(cameras, width, zoom_out=1.3)
    _, z = cam.project(points) if len(points) else (None, np.ones(1))
    back = 0.5 * float(np.median(z[z > 0])) if np.any(z > 0) else 0.0
    w2c = cam.world_to_camera.copy()
    w2c[2, 3] += back
    return replace(cam, world_to_camera=w2c, name="planes_preview")


def render_points(points: np.ndarray, colours: np.ndarray, camera: Camera, radius: int = 1) -> np.ndarray:
    """[H, W, 3] uint8: points splatted as (2 radius + 1)^2 squares, nearest wins, on white."""
    h, w = camera.height, camera.width
    image = np.full((h, w, 3), 255, dtype=np.uint8)
    if len(points) == 0:
        return image
    uv, z = camera.project(points)
    ok = np.isfinite(uv).all(1) & (z > 0)
    u = np.round(uv[ok, 0]).astype(np.int64)
    v = np.round(uv[ok, 1]).astype(np.int64)
    z, c = z[ok], colours[ok]
    zbuf = np.full(h * w, np.inf)
    index = np.full(h * w, -1, dtype=np.int64)
    order = np.argsort(-z)  # far first, so nearer points overwrite
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            uu, vv = u[order] + dx, v[order] + dy
            inside = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
            flat = vv[inside] * w + uu[inside]
            ids = order[inside]
            nearer = z[ids] < zbuf[flat]
            zbuf[flat[nearer]] = z[ids[nearer]]
            index[flat[nearer]] = ids[nearer]
    hit = index >= 0
    image.reshape(-1, 3)[hit] = c[index[hit]]
    return image


def write_points_preview(path: Path, points: np.ndarray, colours: np.ndarray, cameras: Sequence[Camera]) -> Path:
    camera = points_preview_camera(cameras, points)
    return _save_png(Path(path), render_points(points, colours, camera))
