"""The triangle mesh passed between the mesh, export and preview modules."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import open3d as o3d


@dataclass(frozen=True)
class TriangleMesh:
    """A vertex-coloured triangle mesh in the scene's world frame.

    Attributes:
        vertices: [V, 3] float64 positions (metres when the scene scale is known).
        triangles: [F, 3] int64 vertex indices, counter-clockwise seen from the outside.
        colors: [V, 3] float64 RGB in [0, 1].
        normals: [V, 3] float64 unit vertex normals.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    colors: np.ndarray
    normals: np.ndarray

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(self.triangles, dtype=np.int64).reshape(-1, 3)
        c = np.asarray(self.colors, dtype=np.float64).reshape(-1, 3)
        n = np.asarray(self.normals, dtype=np.float64).reshape(-1, 3)
        if len(c) != len(v) or len(n) != len(v):
            raise ValueError(f"colors {c.shape} and normals {n.shape} must match vertices {v.shape}")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError("triangle indices out of range")
        for name, value in (("vertices", v), ("triangles", f), ("colors", c), ("normals", n)):
            object.__setattr__(self, name, value)

    @property
    def num_vertices(self) -> int:
        return len(self.vertices)

    @property
    def num_triangles(self) -> int:
        return len(self.triangles)

    def is_empty(self) -> bool:
        return self.num_triangles == 0

    def area(self) -> float:
        """Total triangle area (square scene units)."""
        corners = self.vertices[self.triangles]
        return float(0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1).sum())


def to_open3d(mesh: TriangleMesh) -> o3d.geometry.TriangleMesh:
    import open3d as o3d

    out = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.triangles.astype(np.int32))
    )
    out.vertex_colors = o3d.utility.Vector3dVector(mesh.colors)
    out.vertex_normals = o3d.utility.Vector3dVector(mesh.normals)
    return out


def from_open3d(mesh: o3d.geometry.TriangleMesh) -> TriangleMesh:
    """Copy an Open3D mesh; vertex normals are computed when it has none, grey when uncoloured."""
    if not mesh.has_vertex_normals():
        mesh.compute_vertex_normals()
    vertices = np.asarray(mesh.vertices)
    colors = np.asarray(mesh.vertex_colors) if mesh.has_vertex_colors() else np.full_like(vertices, 0.5)
    return TriangleMesh(
        vertices=vertices.copy(),
        triangles=np.asarray(mesh.triangles).copy(),
        colors=colors.copy(),
        normals=np.asarray(mesh.vertex_normals).copy(),
    )
