"""Removal of small disconnected pieces (floaters) from a fused mesh."""

from __future__ import annotations

import numpy as np

from g4splat.mesh.types import TriangleMesh


def keep_large_components(
    mesh: TriangleMesh,
    *,
    max_clusters: int = 50,
    min_triangles: int = 50,
    min_fraction: float = 0.0,
) -> TriangleMesh:
    """Keep the largest edge-connected components of `mesh`.

    A component survives when it is among the `max_clusters` largest, has at least
    `min_triangles` triangles and at least `min_fraction` of the largest component's triangles.
    Unreferenced vertices are dropped and indices renumbered.

    Args:
        mesh: the fused mesh.
    Returns:
        The cleaned mesh (the input when it is empty).
    """
    if mesh.is_empty():
        return mesh
    import open3d as o3d

    from g4splat.mesh.types import to_open3d

    o3d_mesh = to_open3d(mesh)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        labels, sizes, _ = o3d_mesh.cluster_connected_triangles()
    labels = np.asarray(labels)
    sizes = np.asarray(sizes)
    order = np.argsort(-sizes, kind="stable")
    keep = np.zeros(len(sizes), dtype=bool)
    keep[order[:max_clusters]] = True
    keep &= sizes >= min_triangles
    keep &= sizes >= min_fraction * sizes.max()
    return _select_triangles(mesh, keep[labels])


def crop_below(mesh: TriangleMesh, up: np.ndarray, height: float) -> TriangleMesh:
    """`mesh` without the triangles whose centroid lies below `height` along `up` [3] (unit)."""
    if mesh.is_empty():
        return mesh
    centroids = mesh.vertices[mesh.triangles].mean(axis=1)
    return _select_triangles(mesh, centroids @ np.asarray(up, dtype=np.float64) >= height)


def _select_triangles(mesh: TriangleMesh, triangle_mask: np.ndarray) -> TriangleMesh:
    triangles = mesh.triangles[triangle_mask]
    used = np.unique(triangles)
    remap = np.full(mesh.num_vertices, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return TriangleMesh(
        vertices=mesh.vertices[used],
        triangles=remap[triangles],
        colors=mesh.colors[used],
        normals=mesh.normals[used],
    )
