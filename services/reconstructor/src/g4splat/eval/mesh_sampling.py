"""Mesh reading, area-uniform surface samples and voxel downsampling (Open3D at the edge)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d


@dataclass(frozen=True)
class SurfaceMesh:
    """A triangle mesh as arrays.

    Attributes:
        vertices: [V, 3] float64 positions, metres, scene world frame.
        triangles: [F, 3] int64 vertex indices (F may be 0 for a point-only PLY).
    """

    vertices: np.ndarray
    triangles: np.ndarray


@dataclass(frozen=True)
class OrientedPoints:
    """Points on a surface with the unit normal of the triangle each was drawn from.

    Attributes:
        points: [N, 3] float64.
        normals: [N, 3] float64, unit length.
    """

    points: np.ndarray
    normals: np.ndarray


def read_mesh(path: str | Path) -> SurfaceMesh:
    """Read a PLY/OBJ/GLB triangle mesh; raises ValueError when the file holds no vertices."""
    mesh = o3d.io.read_triangle_mesh(str(path))
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if len(vertices) == 0:
        raise ValueError(f"{path} holds no vertices (not a mesh, or unreadable)")
    return SurfaceMesh(vertices=vertices, triangles=np.asarray(mesh.triangles, dtype=np.int64))


def triangle_areas(mesh: SurfaceMesh) -> np.ndarray:
    """[F] area of each triangle, square metres."""
    a, b, c = (mesh.vertices[mesh.triangles[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def _to_open3d(mesh: SurfaceMesh) -> o3d.geometry.TriangleMesh:
    return o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.triangles)
    )


def sample_surface(mesh: SurfaceMesh, count: int, seed: int) -> OrientedPoints:
    """`count` points drawn uniformly by area over the mesh surface, with triangle normals.

    Args:
        mesh: a mesh with at least one triangle of positive area.
        count: number of samples.
        seed: seeds Open3D's sampler, so equal meshes and seeds give equal samples.
    Returns:
        OrientedPoints with [count, 3] points and unit normals.
    """
    if count <= 0:
        raise ValueError(f"count must be positive, got {count}")
    # Zero-area triangles have no normal and are never drawn; dropping them keeps Open3D from
    # normalising a zero vector.
    keep = triangle_areas(mesh) > 0
    if not np.any(keep):
        raise ValueError("mesh has no triangle of positive area to sample")
    surface = _to_open3d(SurfaceMesh(mesh.vertices, mesh.triangles[keep]))
    surface.compute_triangle_normals()
    o3d.utility.random.seed(int(seed))
    cloud = surface.sample_points_uniformly(number_of_points=int(count), use_triangle_normal=True)
    return OrientedPoints(
        points=np.asarray(cloud.points, dtype=np.float64),
        normals=np.asarray(cloud.normals, dtype=np.float64),
    )


def voxel_downsample(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Average the points inside each cubic voxel of side `voxel_m` (Open3D's voxel_down_sample).

    Args:
        points: [N, 3] points, metres.
        voxel_m: voxel side in metres.
    Returns:
        [K, 3] points, K <= N, one per occupied voxel.
    """
    if voxel_m <= 0:
        raise ValueError(f"voxel_m must be positive, got {voxel_m}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    return np.asarray(cloud.voxel_down_sample(float(voxel_m)).points, dtype=np.float64)
