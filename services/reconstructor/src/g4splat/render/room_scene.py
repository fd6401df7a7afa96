"""A synthetic surfel scene for benchmarks and tests: a furnished room seen from inside.

Surfels lie flat on the walls, floor, ceiling and two boxes, on jittered grids with density
even over the area, sized so that they cover the surfaces and each spans a few pixels: like a
trained 2DGS scene, unlike uniform noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from g4splat_shared.camera import intrinsics_from_fov, look_at, rotation_to_quaternion
from torch import Tensor

ROOM_SIZE_M = (4.0, 5.0, 2.7)  # x, y, z (z up)


@dataclass(frozen=True)
class SurfelScene:
    """Surfels and one camera, as `rasterize_surfels` takes them.

    Attributes:
        means: [N, 3] metres; quats: [N, 4] (w, x, y, z); scales: [N, 2] metres;
        opacities: [N]; colors: [N, 3] RGB; sh: [N, 16, 3] degree-3 SH whose DC term gives colors;
        world_to_camera: [4, 4]; K: [3, 3]; width, height: pixels.
    """

    means: Tensor
    quats: Tensor
    scales: Tensor
    opacities: Tensor
    colors: Tensor
    sh: Tensor
    world_to_camera: Tensor
    K: Tensor
    width: int
    height: int


@dataclass(frozen=True)
class _Rect:
    """An axis-aligned rectangle: origin plus two edge vectors; the normal faces the room."""

    origin: np.ndarray
    edge_u: np.ndarray
    edge_v: np.ndarray
    normal: np.ndarray
    color: np.ndarray

    @property
    def area(self) -> float:
        return float(np.linalg.norm(self.edge_u) * np.linalg.norm(self.edge_v))


def _box_faces(lo: np.ndarray, hi: np.ndarray, color: np.ndarray) -> list[_Rect]:
    """The five visible faces of a box standing on the floor (outward normals)."""
    dx, dy, dz = hi - lo
    ex, ey, ez = np.eye(3)
    faces = [
        _Rect(np.array([lo[0], lo[1], hi[2]]), ex * dx, ey * dy, ez, color),
        _Rect(lo.copy(), ey * dy, ez * dz, -ex, color * 0.9),
        _Rect(np.array([hi[0], lo[1], lo[2]]), ey * dy, ez * dz, ex, color * 0.9),
        _Rect(lo.copy(), ex * dx, ez * dz, -ey, color * 0.8),
        _Rect(np.array([lo[0], hi[1], lo[2]]), ex * dx, ez * dz, ey, color * 0.8),
    ]
    return faces


def _room_rects() -> list[_Rect]:
    sx, sy, sz = ROOM_SIZE_M
    ex, ey, ez = np.eye(3)
    o = np.zeros(3)
    rects = [
        _Rect(o, ex * sx, ey * sy, ez, np.array([0.55, 0.45, 0.35])),  # floor
        _Rect(o + ez * sz, ex * sx, ey * sy, -ez, np.array([0.9, 0.9, 0.88])),  # ceiling
        _Rect(o, ey * sy, ez * sz, ex, np.array([0.75, 0.7, 0.6])),  # wall x = 0
        _Rect(o + ex * sx, ey * sy, ez * sz, -ex, np.array([0.6, 0.7, 0.75])),  # wall x = sx
        _Rect(o, ex * sx, ez * sz, ey, np.array([0.7, 0.75, 0.6])),  # wall y = 0
        _Rect(o + ey * sy, ex * sx, ez * sz, -ey, np.array([0.8, 0.65, 0.6])),  # wall y = sy
    ]
    rects += _box_faces(np.array([1.2, 2.6, 0.0]), np.array([2.6, 3.5, 0.75]), np.array([0.45, 0.3, 0.2]))
    rects += _box_faces(np.array([3.3, 3.8, 0.0]), np.array([3.95, 4.95, 1.9]), np.array([0.3, 0.35, 0.5]))
    return rects


def room_surfels(
    count: int,
    width: int = 256,
    height: int = 192,
    seed: int = 0,
    dtype: torch.dtype = torch.float32,
    surfel_size: float = 1.0,
) -> SurfelScene:
    """A furnished room covered by `count` surfels, and a camera inside it.

    Args:
        count: number of surfels (all of them in the room; about a third face the camera).
        width, height: image size; the camera has a 70-degree horizontal field of view.
        seed: random seed for positions, orientations, sizes, colours and opacities.
        dtype: float dtype of the tensors.
        surfel_size: scales the surfels (1: standard deviations of 0.5 to 0.8 times the grid
            spacing, which covers the surfaces; each surfel spans a few pixels at 20k surfels
            and 256x192).
    Returns:
        SurfelScene.
    """
    rng = np.random.default_rng(seed)
    rects = _room_rects()
    areas = np.array([r.area for r in rects])
    # Jittered grids, one per face, so that the surfaces are covered without holes.
    per_face = np.floor(count * areas / areas.sum()).astype(int)
    per_face[np.argsort(-(count * areas / areas.sum() - per_face))[: count - per_face.sum()]] += 1
    which, st = [], []
    for index, (rect, n) in enumerate(zip(rects, per_face, strict=True)):
        if n == 0:
            continue
        aspect = np.linalg.norm(rect.edge_u) / np.linalg.norm(rect.edge_v)
        nu = max(1, int(round(np.sqrt(n * aspect))))
        nv = int(np.ceil(n / nu))
        cells = rng.permutation(nu * nv)[:n]
        jitter = rng.random((n, 2))
        st.append(np.stack([(cells % nu + jitter[:, 0]) / nu, (cells // nu + jitter[:, 1]) / nv], axis=1))
        which.append(np.full(n, index))
    which = np.concatenate(which)
    st = np.concatenate(st)
    origin = np.stack([r.origin for r in rects])[which]
    edge_u = np.stack([r.edge_u for r in rects])[which]
    edge_v = np.stack([r.edge_v for r in rects])[which]
    normal = np.stack([r.normal for r in rects])[which]
    base = np.stack([r.color for r in rects])[which]
    # Lift surfels 1 mm off their surface so coplanar faces do not fight.
    means = origin + st[:, :1] * edge_u + st[:, 1:] * edge_v + 1e-3 * normal

    # Tangent frames: a random in-plane angle around the face normal.
    tangent = edge_u / np.linalg.norm(edge_u, axis=1, keepdims=True)
    bitangent = np.cross(normal, tangent)
    angle = rng.uniform(0.0, np.pi, size=(count, 1))
    t_u = np.cos(angle) * tangent + np.sin(angle) * bitangent
    t_v = np.cross(normal, t_u)
    rotations = np.stack([t_u, t_v, normal], axis=-1)
    quats = rotation_to_quaternion(rotations)

    spacing = np.sqrt(areas.sum() / count)
    scales = spacing * surfel_size * rng.uniform(0.5, 0.8, size=(count, 2))
    pattern = 0.08 * np.sin(7.0 * means[:, :1]) * np.cos(5.0 * means[:, 1:2] + 3.0 * means[:, 2:3])
    colors = np.clip(base + pattern + rng.normal(0.0, 0.03, size=(count, 3)), 0.02, 0.98)
    opacities = rng.uniform(0.6, 0.95, size=count)

    sh = np.zeros((count, 16, 3))
    sh_dc = 0.28209479177387814
    sh[:, 0] = (colors - 0.5) / sh_dc
    sh[:, 1:] = rng.normal(0.0, 0.02, size=(count, 15, 3))

    eye = np.array([0.6, 0.5, 1.5])
    world_to_camera = look_at(eye, np.array([3.0, 4.2, 0.9]), np.array([0.0, 0.0, 1.0]))
    K = intrinsics_from_fov(width, height, 70.0)

    def t(a: np.ndarray) -> Tensor:
        return torch.as_tensor(np.ascontiguousarray(a), dtype=dtype)

    return SurfelScene(
        means=t(means),
        quats=t(quats),
        scales=t(scales),
        opacities=t(opacities),
        colors=t(colors),
        sh=t(sh),
        world_to_camera=t(world_to_camera),
        K=t(K),
        width=width,
        height=height,
    )
