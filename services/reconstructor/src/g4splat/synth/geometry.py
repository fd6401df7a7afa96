"""Triangle primitives with a surface parametrisation for procedural texturing.

Every triangle carries, per corner, 2D surface coordinates in metres (`corner_uv`) and a
shading normal (`corner_normals`). A ray hit's barycentrics interpolate both, so a texture is
a function of where on the surface the hit lies, rigid with the object that owns it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_MAX_ASPECT = 8.0


@dataclass(frozen=True)
class MeshPart:
    """Triangles of one or more primitives.

    Attributes:
        vertices: [V, 3] positions (metres).
        triangles: [T, 3] vertex indices; corners in counter-clockwise order seen from the
            side the face normal points to.
        corner_uv: [T, 3, 2] surface coordinates of each corner (metres).
        corner_normals: [T, 3, 3] unit shading normals of each corner.
        material: [T] index into the scene's material table.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    corner_uv: np.ndarray
    corner_normals: np.ndarray
    material: np.ndarray

    def __post_init__(self) -> None:
        t = len(self.triangles)
        shapes = {
            "vertices": (self.vertices.shape[1:], (3,)),
            "triangles": (self.triangles.shape[1:], (3,)),
            "corner_uv": (self.corner_uv.shape, (t, 3, 2)),
            "corner_normals": (self.corner_normals.shape, (t, 3, 3)),
            "material": (self.material.shape, (t,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"{name} has shape {got}, expected {want}")

    @property
    def triangle_count(self) -> int:
        return len(self.triangles)

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> MeshPart:
        """The part moved rigidly: x -> rotation @ x + translation. Surface coordinates stay."""
        rotation = np.asarray(rotation, dtype=np.float64)
        return MeshPart(
            vertices=self.vertices @ rotation.T + np.asarray(translation, dtype=np.float64),
            triangles=self.triangles,
            corner_uv=self.corner_uv,
            corner_normals=self.corner_normals @ rotation.T,
            material=self.material,
        )

    def face_normals(self) -> np.ndarray:
        """[T, 3] unit geometric normals (right-hand rule over the corners)."""
        tri = self.vertices[self.triangles]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def concatenate(parts: Sequence[MeshPart]) -> MeshPart:
    """One part holding all triangles of `parts`, in order."""
    if not parts:
        raise ValueError("nothing to concatenate")
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    return MeshPart(
        vertices=np.concatenate([p.vertices for p in parts]),
        triangles=np.concatenate([p.triangles + o for p, o in zip(parts, offsets, strict=True)]),
        corner_uv=np.concatenate([p.corner_uv for p in parts]),
        corner_normals=np.concatenate([p.corner_normals for p in parts]),
        material=np.concatenate([p.material for p in parts]),
    )


def rotation_z(yaw: float) -> np.ndarray:
    """[3, 3] rotation by `yaw` radians about +z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quad(
    origin: np.ndarray,
    edge_u: np.ndarray,
    edge_v: np.ndarray,
    material: int,
    uv_origin: tuple[float, float] = (0.0, 0.0),
) -> MeshPart:
    """The parallelogram origin + a * edge_u + b * edge_v, a, b in [0, 1].

    Its normal is edge_u x edge_v; surface coordinates run along the two edges in metres,
    starting at `uv_origin` so that neighbouring quads can continue one pattern. A long thin
    quad is cut across its length into pieces at most `_MAX_ASPECT` times longer than wide:
    sliver triangles defeat float32 closest-point queries on the ground-truth mesh.
    """
    o, eu, ev = (np.asarray(x, dtype=np.float64) for x in (origin, edge_u, edge_v))
    lu, lv = float(np.linalg.norm(eu)), float(np.linalg.norm(ev))
    nu = max(1, int(np.ceil(lu / (_MAX_ASPECT * lv))))
    nv = max(1, int(np.ceil(lv / (_MAX_ASPECT * lu))))
    a, b = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1))
    a, b = a.ravel(), b.ravel()
    vertices = o + a[:, None] * eu + b[:, None] * ev
    u0, v0 = uv_origin
    uv = np.column_stack([u0 + a * lu, v0 + b * lv])
    i, j = np.meshgrid(np.arange(nu), np.arange(nv))
    c00 = (j * (nu + 1) + i).ravel()
    c10, c01 = c00 + 1, c00 + nu + 1
    c11 = c01 + 1
    triangles = np.concatenate([np.stack([c00, c10, c11], 1), np.stack([c00, c11, c01], 1)])
    normal = np.cross(eu, ev)
    normal /= np.linalg.norm(normal)
    count = len(triangles)
    return MeshPart(
        vertices=vertices,
        triangles=triangles,
        corner_uv=uv[triangles],
        corner_normals=np.broadcast_to(normal, (count, 3, 3)).copy(),
        material=np.full(count, material, dtype=np.int32),
    )


def box(
    size: Sequence[float],
    center: Sequence[float],
    material: int,
    uv_offset: tuple[float, float] = (0.0, 0.0),
) -> MeshPart:
    """An axis-aligned box with outward faces.

    Args:
        size: [3] extents (metres); center: [3] centre.
        material: material index of all faces.
        uv_offset: added to every face's surface coordinates, so that boxes sharing a
            material do not repeat one patch of texture.
    Each face's u runs along its longer side, so wood grain follows a plank or a leg.
    """
    size = np.asarray(size, dtype=np.float64)
    center = np.asarray(center, dtype=np.float64)
    low = center - size / 2
    faces = []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        if size[b] > size[a]:
            a, b = b, a
        for side in (0, 1):
            origin = low.copy()
            origin[axis] += side * size[axis]
            eu, ev = np.zeros(3), np.zeros(3)
            eu[a], ev[b] = size[a], size[b]
            outward = np.zeros(3)
            outward[axis] = 1.0 if side else -1.0
            face = quad(origin, eu, ev, material, uv_offset)
            faces.append(face if np.dot(np.cross(eu, ev), outward) > 0 else flipped(face))
    return concatenate(faces)


def flipped(part: MeshPart) -> MeshPart:
    """The same triangles facing the other way (reversed winding, negated normals)."""
    order = [0, 2, 1]
    return MeshPart(
        vertices=part.vertices,
        triangles=part.triangles[:, order],
        corner_uv=part.corner_uv[:, order],
        corner_normals=-part.corner_normals[:, order],
        material=part.material,
    )


def cylinder(
    radius: float,
    height: float,
    base_center: Sequence[float],
    material: int,
    segments: int = 24,
    caps: bool = True,
    top_radius: float | None = None,
) -> MeshPart:
    """A vertical cylinder (or truncated cone when `top_radius` differs).

    Args:
        radius: bottom radius (metres); top_radius: top radius, default `radius`.
        height: along +z from `base_center` [3].
        segments: facets around; caps: close both ends with discs.
    Surface coordinates: side (arc length at the bottom radius, height); caps (x, y).
    """
    top = radius if top_radius is None else top_radius
    c = np.asarray(base_center, dtype=np.float64)
    facet = 2 * np.pi * max(radius, top) / segments
    rings = max(1, int(np.ceil(height / (_MAX_ASPECT * facet))))
    ang = np.linspace(0.0, 2 * np.pi, segments + 1)
    level = np.linspace(0.0, 1.0, rings + 1)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    r = radius + (top - radius) * level
    vertices = (
        np.concatenate(
            [
                np.column_stack([ring * rk, np.full(segments + 1, lk * height)])
                for rk, lk in zip(r, level, strict=True)
            ]
        )
        + c
    )
    i, k = np.meshgrid(np.arange(segments), np.arange(rings))
    a = (k * (segments + 1) + i).ravel()
    b, d = a + 1, a + segments + 1
    triangles = np.concatenate([np.stack([a, b, d + 1], 1), np.stack([a, d + 1, d], 1)])
    arc = ang * radius
    uv = np.concatenate(
        [np.column_stack([arc, np.full(segments + 1, lk * height)]) for lk in level]
    )
    slope = (radius - top) / height
    normals = np.column_stack([ring, np.full(segments + 1, slope)])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.tile(normals, (rings + 1, 1))
    side = MeshPart(
        vertices=vertices,
        triangles=triangles,
        corner_uv=uv[triangles],
        corner_normals=normals[triangles],
        material=np.full(len(triangles), material, dtype=np.int32),
    )
    if not caps:
        return side
    return concatenate(
        [
            side,
            _disc(c, radius, segments, material, up=False),
            _disc(c + [0.0, 0.0, height], top, segments, material, up=True),
        ]
    )


def _disc(center: np.ndarray, radius: float, segments: int, material: int, up: bool) -> MeshPart:
    ang = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    rim = np.column_stack([np.cos(ang) * radius, np.sin(ang) * radius, np.zeros(segments)])
    vertices = np.concatenate([center[None], rim + center])
    i = np.arange(segments)
    triangles = np.stack([np.zeros(segments, dtype=int), 1 + i, 1 + (i + 1) % segments], 1)
    if not up:
        triangles = triangles[:, [0, 2, 1]]
    normal = np.array([0.0, 0.0, 1.0 if up else -1.0])
    uv = (vertices[:, :2] - center[:2] + radius)[triangles]
    return MeshPart(
        vertices=vertices,
        triangles=triangles,
        corner_uv=uv,
        corner_normals=np.broadcast_to(normal, (segments, 3, 3)).copy(),
        material=np.full(segments, material, dtype=np.int32),
    )


def ellipsoid(
    radii: Sequence[float],
    center: Sequence[float],
    material: int,
    segments: int = 16,
    rings: int = 10,
) -> MeshPart:
    """An axis-aligned UV ellipsoid with semi-axes `radii` [3] (metres) around `center` [3].

    Surface coordinates: (longitude, latitude) as arc lengths on a sphere of the mean
    horizontal radius (metres).
    """
    c = np.asarray(center, dtype=np.float64)
    scale = np.asarray(radii, dtype=np.float64)
    lon = np.linspace(0.0, 2 * np.pi, segments + 1)
    lat = np.linspace(-np.pi / 2, np.pi / 2, rings + 1)
    LAT, LON = np.meshgrid(lat, lon, indexing="ij")
    unit = np.stack([np.cos(LAT) * np.cos(LON), np.cos(LAT) * np.sin(LON), np.sin(LAT)], -1)
    vertices = (unit * scale).reshape(-1, 3) + c
    normals = (unit / scale).reshape(-1, 3)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    r_uv = float(scale[:2].mean())
    uv = np.stack([LON * r_uv, LAT * r_uv], -1).reshape(-1, 2)
    r, s = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a = (r * (segments + 1) + s).reshape(-1)
    b, d = a + 1, a + segments + 1
    e = d + 1
    triangles = np.concatenate([np.stack([a, b, e], -1), np.stack([a, e, d], -1)])
    tri = vertices[triangles]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    triangles = triangles[area > 1e-12 * float(scale.max()) ** 2]
    return MeshPart(
        vertices=vertices,
        triangles=triangles,
        corner_uv=uv[triangles],
        corner_normals=normals[triangles],
        material=np.full(len(triangles), material, dtype=np.int32),
    )


def sphere(radius: float, center: Sequence[float], material: int, segments: int = 16) -> MeshPart:
    """A UV sphere (see `ellipsoid`)."""
    return ellipsoid((radius, radius, radius), center, material, segments, max(segments // 2, 4))


def box_between(
    low: Sequence[float],
    high: Sequence[float],
    material: int,
    uv_offset: tuple[float, float] = (0.0, 0.0),
) -> MeshPart:
    """The axis-aligned box with opposite corners `low` [3] and `high` [3] (see `box`)."""
    low_, high_ = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    return box(high_ - low_, (low_ + high_) / 2, material, uv_offset)
