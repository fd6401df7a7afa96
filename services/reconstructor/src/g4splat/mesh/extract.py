"""Depth (and normal) maps of rendered views -> surface -> cleaned mesh.

`SurfaceMethod.TSDF` is 2DGS's mesh extraction; the others are alternatives (see `config`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.mesh.clean import keep_large_components
from g4splat.mesh.config import FusedDepth, MeshConfig, SurfaceMethod
from g4splat.mesh.normal_weight import weighted_passes
from g4splat.mesh.poisson import oriented_points, poisson_surface
from g4splat.mesh.tsdf import DepthView, TsdfParams, derive_tsdf_params, fuse_tsdf
from g4splat.mesh.types import TriangleMesh
from g4splat.render.surfels import SurfelRender


@dataclass(frozen=True)
class ExtractedMesh:
    """The cleaned mesh, the method, the fusion settings used, and the size before cleaning."""

    mesh: TriangleMesh
    params: TsdfParams
    fused_triangles: int
    surface: SurfaceMethod = SurfaceMethod.TSDF

    def summary(self) -> dict[str, float | int | str]:
        return {
            "surface": self.surface.value,
            "vertices": self.mesh.num_vertices,
            "triangles": self.mesh.num_triangles,
            "fused_triangles": self.fused_triangles,
            "voxel_size": self.params.voxel_size,
            "sdf_trunc": self.params.sdf_trunc,
            "depth_max": self.params.depth_max,
        }


def depth_view(
    render: SurfelRender,
    camera: Camera,
    config: MeshConfig,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> DepthView:
    """The depth `config.depth` selects, blanked where alpha < `config.min_alpha`; the
    surface colour: the render with the background taken out and divided by alpha, so that a
    half-transparent surface is not fused darker (or lighter) than it is (2DGS fuses the
    composited colour; where alpha is near 1 the two agree); and the unit rendered normals,
    0 where the depth is blanked or no normal renders.
    """
    depth = render.depth_median if config.depth is FusedDepth.MEDIAN else render.depth_expected
    depth = np.where(render.alpha >= config.min_alpha, depth, 0.0).astype(np.float32)
    alpha = render.alpha[..., None]
    behind = (1.0 - alpha) * np.asarray(background, dtype=np.float32)
    surface = (render.rgb - behind) / np.maximum(alpha, 1e-6)
    length = np.linalg.norm(render.normals_world, axis=-1, keepdims=True)
    keep = (depth[..., None] > 0) & (length > 1e-6)
    normals = np.where(keep, render.normals_world / np.maximum(length, 1e-6), 0.0).astype(np.float32)
    return DepthView(camera=camera, depth=depth, rgb=np.clip(surface, 0.0, 1.0), normals=normals)


def extract_mesh(views: Sequence[DepthView], config: MeshConfig, threads: int = 1) -> ExtractedMesh:
    """Extract the surface of `views` with `config.surface` and keep the large components.

    `threads` bounds the Poisson solver's threads (TSDF integration is Open3D's own).

    Raises:
        ValueError: no view has valid depth (and `config.depth_max` is unset), or the method
            needs normals and a view has none.
    """
    params = derive_tsdf_params([v.depth for v in views], config)
    fused = _surface(views, params, config, threads)
    mesh = keep_large_components(
        fused,
        max_clusters=config.max_clusters,
        min_triangles=config.min_cluster_triangles,
        min_fraction=config.min_cluster_fraction,
    )
    return ExtractedMesh(mesh=mesh, params=params, fused_triangles=fused.num_triangles, surface=config.surface)


def _surface(views: Sequence[DepthView], params: TsdfParams, config: MeshConfig, threads: int) -> TriangleMesh:
    if config.surface is SurfaceMethod.TSDF:
        return fuse_tsdf(views, params)
    if config.surface is SurfaceMethod.TSDF_NORMAL:
        return fuse_tsdf(weighted_passes(views, config.weight_levels, config.min_ray_cosine), params)
    return poisson_surface(
        oriented_points(views, params.depth_max),
        depth=config.poisson_depth,
        density_quantile=config.poisson_density_quantile,
        point_voxel=config.poisson_point_voxels * params.voxel_size,
        crop_margin=params.sdf_trunc,
        threads=threads,
    )
