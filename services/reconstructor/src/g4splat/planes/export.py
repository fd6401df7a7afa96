"""What the planes stage shows: planes.json, a coloured point cloud of the planes, overlays
(paths relative to the job's output folder).

    planes.json                             per global plane: normal, offset, centroid, area,
                                            inliers, members [(view, local id)], views
    work/planes/planes_points.ply           plane pixels lifted with the plane-aware depth,
                                            coloured by global plane
    work/planes/planes_points.png           those points from above (a dollhouse view)
    work/planes/<stem>.overlay.png          the image with its planes coloured by global plane
"""

from __future__ import annotations

import colorsys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json, atomic_write_with
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.scene_io.ply import write_vertex_ply
from PIL import Image

from g4splat.job.layout import PLANES_JSON
from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth
from g4splat.planes.plane_masks import PlaneMasks
from g4splat.planes.scene_planes import PlaneView, ScenePlanes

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


@dataclass(frozen=True)
class PlanePoints:
    """Points on the fitted planes.

    Attributes:
        points: [N, 3] world points; colours: [N, 3] uint8 (by global plane);
        normals: [N, 3] their plane's unit normal, facing the view the point came from.
    """

    points: np.ndarray
    colours: np.ndarray
    normals: np.ndarray


def plane_points(
    views: Sequence[PlaneView],
    masks: Mapping[str, PlaneMasks],
    depths: Mapping[str, PlaneAwareDepth],
    planes: ScenePlanes,
    per_view: int = 50_000,
) -> PlanePoints:
    """Every view's plane pixels lifted with its plane-aware depth, at most `per_view` per view."""
    xyz, rgb, nrm = [], [], []
    for view in views:
        depth = depths[view.name]
        ids = planes.global_ids(view.name)
        geometry = planes.view_planes(view.name)
        labels = masks[view.name].labels
        on_plane = depth.source == DepthSource.PLANE
        stride = max(1, int(np.ceil(np.sqrt(on_plane.sum() / per_view)))) if on_plane.any() else 1
        keep = np.zeros_like(on_plane)
        keep[::stride, ::stride] = True
        keep &= on_plane
        lifted = view.camera.unproject_depth(np.where(keep, depth.depth, 0.0).astype(np.float64))[keep]
        local = labels[keep].astype(np.int64)
        count = max(masks[view.name].count, 1)
        colour_lut = np.array([plane_colour(ids.get(i, 0)) for i in range(count)])
        normal_lut = np.array([geometry[i].normal if i in geometry else np.zeros(3) for i in range(count)])
        normals = normal_lut[local]
        towards = np.einsum("ij,ij->i", normals, view.camera.center - lifted) < 0
        normals[towards] *= -1.0
        xyz.append(lifted)
        rgb.append(colour_lut[local])
        nrm.append(normals)
    if not xyz:
        return PlanePoints(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros((0, 3)))
    return PlanePoints(np.concatenate(xyz), np.concatenate(rgb).astype(np.uint8), np.concatenate(nrm))


def write_points_ply(path: Path, points: np.ndarray, colours: np.ndarray) -> Path:
    p = points.astype(np.float32)
    return write_vertex_ply(
        path,
        {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "red": colours[:, 0], "green": colours[:, 1], "blue": colours[:, 2]},
    )


def dollhouse_camera(cameras: Sequence[Camera], points: np.ndarray, width: int = 480, height: int = 360) -> Camera:
    """A camera above and behind the scene looking down at its centre: up is the cameras' mean
    up (-y of OpenCV cameras), "behind" is against their mean horizontal viewing direction."""
    up = -np.mean([c.R[1] for c in cameras], axis=0)
    up /= np.linalg.norm(up)
    forward = np.mean([c.R[2] for c in cameras], axis=0)
    forward -= (forward @ up) * up
    if np.linalg.norm(forward) < 1e-6:
        forward = np.cross(up, [1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.cross(up, [0.0, 1.0, 0.0])
    forward /= np.linalg.norm(forward)
    centre = np.median(points, axis=0) if len(points) else np.mean([c.center for c in cameras], axis=0)
    spread = float(np.percentile(np.linalg.norm(points - centre, axis=1), 90)) if len(points) else 1.0
    eye = centre + 1.6 * spread * up - 1.6 * spread * forward
    K = intrinsics_from_fov(width, height, 60.0)
    return Camera(K, width, height, look_at(eye, centre, up), name="planes_preview")


def render_points(
    points: np.ndarray, colours: np.ndarray, camera: Camera, normals: np.ndarray | None = None, radius: int = 1
) -> np.ndarray:
    """[H, W, 3] uint8: points splatted as (2 radius + 1)^2 squares, nearest wins, on white.

    With `normals` [N, 3], points whose normal faces away from the camera are culled (a
    dollhouse view: the near walls' backs do not hide the room).
    """
    h, w = camera.height, camera.width
    image = np.full((h, w, 3), 255, dtype=np.uint8)
    if len(points) == 0:
        return image
    uv, z = camera.project(points)
    ok = np.isfinite(uv).all(1) & (z > 0)
    if normals is not None:
        ok &= np.einsum("ij,ij->i", normals, camera.center - points) > 0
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


def write_points_preview(path: Path, cloud: PlanePoints, cameras: Sequence[Camera]) -> Path:
    camera = dollhouse_camera(cameras, cloud.points)
    return _save_png(Path(path), render_points(cloud.points, cloud.colours, camera, cloud.normals))


ORIENTATION_COLOURS = np.array(
    [(0, 0, 0), (220, 60, 50), (60, 80, 220), (60, 200, 80), (230, 200, 50)], dtype=np.float64
)
"""Unknown, floor, ceiling, wall x, wall y (`g4splat.layout.orientation.Orientation`)."""


def layout_picture(image: np.ndarray, labels: np.ndarray, depth: np.ndarray, source: np.ndarray) -> np.ndarray:
    """[H, 3W + 2 gaps, 3] uint8: the image under its orientation labels | the layout depth
    (turbo, near dark, black where none) | where the layout supervises (green) beside the
    measured and plane pixels (grey) and the unsupervised ones (black)."""
    from matplotlib import colormaps

    tint = np.where(labels[..., None] > 0, 0.45 * image + 0.55 * ORIENTATION_COLOURS[labels], 0.5 * image)
    known = np.isfinite(depth)
    lo, hi = (np.percentile(depth[known], [2, 98]) if known.any() else (0.0, 1.0))
    scaled = np.clip((np.where(known, depth, lo) - lo) / max(hi - lo, 1e-9), 0, 1)
    coloured = colormaps["turbo"](scaled)[..., :3] * 255
    coloured[~known] = 0
    used = np.zeros(image.shape)
    used[np.isin(source, [DepthSource.PLANE, DepthSource.CHART, DepthSource.INITIAL, DepthSource.NEAR_MEASURED])] = 150
    used[source == DepthSource.LAYOUT] = (60, 200, 90)
    gap = np.full((image.shape[0], 4, 3), 255.0)
    return np.concatenate([tint, gap, coloured, gap, used], axis=1).astype(np.uint8)


def write_layout_pictures(
    folder: Path, views: Mapping[str, PlaneView], layout: Any, depths: Mapping[str, PlaneAwareDepth]
) -> list[Path]:
    """`<stem>.layout.png` for every view with a layout (`layout_picture`)."""
    paths = []
    for name, found in layout.views.items():
        picture = layout_picture(views[name].image, found.orientation.labels, found.depth.depth, depths[name].source)
        paths.append(_save_png(Path(folder) / f"{Path(name).stem}.layout.png", picture))
    return paths
