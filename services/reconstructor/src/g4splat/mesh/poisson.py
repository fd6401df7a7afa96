"""Screened Poisson reconstruction of the oriented points of rendered depth and normals.

Poisson closes the surface across what no view saw; those parts rest on few samples, so the
vertices of low sample density are trimmed and the rest is cropped to the samples' bounding box.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from g4splat.mesh.tsdf import DepthView
from g4splat.mesh.types import TriangleMesh, from_open3d


@dataclass(frozen=True)
class OrientedPoints:
    """Surface samples.

    Attributes:
        points: [N, 3] world positions.
        normals: [N, 3] unit normals (facing the camera that saw them).
        colors: [N, 3] RGB in [0, 1].
    """

    points: np.ndarray
    normals: np.ndarray
    colors: np.ndarray


def oriented_points(views: Iterable[DepthView], depth_max: float) -> OrientedPoints:
    """Back-project every pixel with depth in (0, depth_max] and a unit normal.

    Raises:
        ValueError: a view carries no normals, or no pixel qualifies.
    """
    points, normals, colors = [], [], []
    for view in views:
        if view.normals is None:
            raise ValueError(f"view {view.camera.name} has no normals")
        length = np.linalg.norm(view.normals, axis=-1)
        valid = np.isfinite(view.depth) & (view.depth > 0) & (view.depth <= depth_max) & (length > 0.5)
        points.append(view.camera.unproject_depth(np.where(valid, view.depth, 0.0))[valid])
        normals.append(view.normals[valid] / length[valid, None])
        colors.append(view.rgb[valid])
    if not points or sum(len(p) for p in points) == 0:
        raise ValueError("no oriented point to reconstruct from")
    return OrientedPoints(np.concatenate(points), np.concatenate(normals), np.concatenate(colors))


def poisson_surface(
    samples: OrientedPoints,
    *,
    depth: int,
    density_quantile: float,
    point_voxel: float,
    crop_margin: float,
    threads: int = 1,
) -> TriangleMesh:
    """Screened Poisson surface of `samples`, trimmed by density and cropped to their extent.

    Args:
        samples: oriented, coloured points.
        depth: octree depth of the reconstruction.
        density_quantile: vertices below this quantile of the per-vertex sample density go.
        point_voxel: samples are averaged on a grid this fine first (0: not).
        crop_margin: the crop box is the samples' bounding box grown by this on every side.
        threads: PoissonRecon's threads; Open3D's default (all cores) ran 3-5x slower than one
            thread on two cores shared with other jobs.
    Returns:
        The mesh with colours interpolated from the samples (possibly empty).
    """
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(samples.points.astype(np.float64)))
    cloud.normals = o3d.utility.Vector3dVector(samples.normals.astype(np.float64))
    cloud.colors = o3d.utility.Vector3dVector(np.clip(samples.colors, 0.0, 1.0).astype(np.float64))
    if point_voxel > 0:
        cloud = cloud.voxel_down_sample(point_voxel)
        cloud.normalize_normals()
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh, densities = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            cloud, depth=depth, n_threads=max(1, threads)
        )
    densities = np.asarray(densities)
    if len(densities) and density_quantile > 0:
        mesh.remove_vertices_by_mask(densities < np.quantile(densities, density_quantile))
    box = o3d.geometry.AxisAlignedBoundingBox(
        samples.points.min(axis=0) - crop_margin, samples.points.max(axis=0) + crop_margin
    )
    mesh = mesh.crop(box)
    mesh.remove_unreferenced_vertices()
    mesh.compute_vertex_normals()
    return from_open3d(mesh)
