"""Ray-cast rendering of a scene mesh: RGB, z-depth and world normals per view.

One `cast_rays` call per view over all pixels (Open3D's Embree-backed `RaycastingScene`),
procedural albedo from the hit's surface coordinates, Lambertian shading by point lights
with occlusion-ray shadows, and an ambient term.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import open3d as o3d
from g4splat_shared.camera import Camera

from g4splat.synth.geometry import MeshPart
from g4splat.synth.room import PointLight
from g4splat.synth.textures import Material, MaterialTable, albedo, linear_to_srgb8

_SHADOW_BIAS = 1e-3


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of [N, 3] arrays (faster than a reduction over a short axis)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _interpolate(weights: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """[N, C] barycentric blend of corners [N, 3, C] with weights [N, 3]."""
    return (
        weights[:, 0:1] * corners[:, 0]
        + weights[:, 1:2] * corners[:, 1]
        + weights[:, 2:3] * corners[:, 2]
    )


@dataclass(frozen=True)
class RayHits:
    """What rays hit. All [N] unless noted; misses have t = inf and triangle = -1.

    Attributes:
        t: float32 ray parameter of the hit (distance in units of each direction's length).
        triangle: hit triangle index into the scene mesh.
        barycentric: [N, 2] weights (b1, b2) of corners 1 and 2; corner 0 gets 1 - b1 - b2.
    """

    t: np.ndarray
    triangle: np.ndarray
    barycentric: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return np.isfinite(self.t)


@dataclass(frozen=True)
class RenderedView:
    """One view. rgb: [H, W, 3] uint8 sRGB; depth: [H, W] float32 camera z (metres), 0 where
    nothing was hit; normals: [H, W, 3] float32 unit world normals facing the camera, 0 where
    nothing was hit."""

    rgb: np.ndarray
    depth: np.ndarray
    normals: np.ndarray


@dataclass(frozen=True)
class Shading:
    """Lighting of a scene. ambient: irradiance from everywhere; falloff: metres at which a
    light's irradiance halves; shadows: trace occlusion rays to the lights."""

    lights: tuple[PointLight, ...]
    ambient: float
    falloff: float
    shadows: bool = True


class SceneRaycaster:
    """A scene mesh loaded into Open3D's raycaster, with its materials and lights."""

    def __init__(self, mesh: MeshPart, materials: Sequence[Material], shading: Shading) -> None:
        self.mesh = mesh
        self.table = MaterialTable.build(materials)
        self.shading = shading
        self._face_normals = mesh.face_normals().astype(np.float32)
        self._corner_normals = mesh.corner_normals.astype(np.float32)
        self._corner_uv = mesh.corner_uv.astype(np.float32)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(mesh.vertices.astype(np.float32)),
            o3d.core.Tensor(mesh.triangles.astype(np.uint32)),
        )

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """Closest hits of rays. origins: [N, 3] or [3]; directions: [N, 3], any length."""
        rays = np.empty((len(directions), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        out = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = out["t_hit"].numpy()
        triangle = out["primitive_ids"].numpy().astype(np.int64)
        triangle[~np.isfinite(t)] = -1
        return RayHits(t, triangle, out["primitive_uvs"].numpy())

    def occluded(self, origins: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """[N] True where a surface lies strictly between origins [N, 3] and targets [N, 3]."""
        rays = np.empty((len(origins), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = targets
        rays[:, 3:] -= origins
        return self._scene.test_occlusions(o3d.core.Tensor(rays), tfar=1.0 - 1e-4).numpy()

    def distance(self, points: np.ndarray) -> np.ndarray:
        """[N] unsigned distance (metres) from points [N, 3] to the nearest surface."""
        query = o3d.core.Tensor(np.asarray(points, dtype=np.float32).reshape(-1, 3))
        return self._scene.compute_distance(query).numpy().astype(np.float64)

    def depth(self, camera: Camera) -> np.ndarray:
        """[H, W] z-depth of `camera`'s view (metres), 0 where nothing is hit."""
        origin, directions = camera.pixel_rays()
        hits = self.cast(origin, directions.reshape(-1, 3))
        return np.where(hits.hit, hits.t, 0.0).reshape(camera.height, camera.width)

    def render(self, camera: Camera) -> RenderedView:
        """RGB, z-depth and world normals of `camera`'s view (pinhole, distortion ignored)."""
        origin, directions = camera.pixel_rays()
        d = directions.reshape(-1, 3).astype(np.float32)
        hits = self.cast(origin, d)
        h = hits.hit
        n_pix = len(d)
        rgb = np.zeros((n_pix, 3), dtype=np.float32)
        depth = np.zeros(n_pix, dtype=np.float32)
        normals = np.zeros((n_pix, 3), dtype=np.float32)
        if np.any(h):
            tri = hits.triangle[h]
            dh = d[h]
            t = hits.t[h]
            points = origin.astype(np.float32) + t[:, None] * dh
            b = hits.barycentric[h]
            weights = np.column_stack([1.0 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]])
            geometric = self._face_normals[tri]
            toward = _dot(geometric, dh)
            facing = np.where(toward > 0, np.float32(-1.0), np.float32(1.0))
            geometric *= facing[:, None]
            smooth = _interpolate(weights, self._corner_normals[tri])
            smooth *= (facing / np.maximum(np.sqrt(_dot(smooth, smooth)), 1e-12))[:, None]
            uv = _interpolate(weights, self._corner_uv[tri])
            ray_length = np.sqrt(_dot(dh, dh))
            cosine = np.abs(toward) / ray_length
            footprint = t * ray_length / np.float32(camera.fx) / np.sqrt(np.maximum(cosine, 0.05))
            base = albedo(self.table, self.mesh.material[tri], uv, footprint)
            rgb[h] = base * self.irradiance(points, geometric, smooth)
            depth[h] = t
            normals[h] = geometric
        return RenderedView(
            rgb=linear_to_srgb8(rgb).reshape(camera.height, camera.width, 3),
            depth=depth.reshape(camera.height, camera.width),
            normals=normals.reshape(camera.height, camera.width, 3),
        )

    def irradiance(
        self, points: np.ndarray, geometric: np.ndarray, smooth: np.ndarray
    ) -> np.ndarray:
        """[N, 3] light arriving at surface points.

        Args:
            points: [N, 3]; geometric: [N, 3] face normals on the lit side; smooth: [N, 3]
            interpolated shading normals.
        """
        s = self.shading
        sky = (s.ambient * (0.85 + 0.15 * smooth[:, 2])).astype(np.float32)
        total = np.repeat(sky[:, None], 3, axis=1)
        lifted = points + np.float32(_SHADOW_BIAS) * geometric
        for light in s.lights:
            position = np.asarray(light.position, dtype=np.float32)
            to_light = position - points
            distance = np.sqrt(_dot(to_light, to_light))
            to_light /= np.maximum(distance, 1e-9)[:, None]
            lambert = np.clip(_dot(smooth, to_light), 0.0, None)
            lambert *= _dot(geometric, to_light) > 0
            if s.shadows:
                lit = np.nonzero(lambert > 0)[0]
                lambert[lit[self.occluded(lifted[lit], position)]] = 0.0
            falloff = light.intensity / (1.0 + (distance / s.falloff) ** 2)
            total += (lambert * falloff)[:, None] * np.asarray(light.color, dtype=np.float32)
        return total
