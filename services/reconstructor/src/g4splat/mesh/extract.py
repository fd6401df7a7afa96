"""Depth maps of rendered views -> TSDF -> cleaned mesh (2DGS's mesh extraction)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.mesh.clean import keep_large_components
from g4splat.mesh.config import FusedDepth, MeshConfig
from g4splat.mesh.tsdf import DepthView, TsdfParams, derive_tsdf_params, fuse_tsdf
from g4splat.mesh.types import TriangleMesh
from g4splat.render.surfels import SurfelRender


@dataclass(frozen=True)
class ExtractedMesh:
    """The cleaned mesh, the fusion settings used, and the size before cleaning."""

    mesh: TriangleMesh
    params: TsdfParams
    fused_triangles: int

    def summary(self) -> dict[str, float | int]:
        return {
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
    """The depth `config.depth` selects, blanked where alpha < `config.min_alpha`, and the
    surface colour: the render with the background taken out and divided by alpha, so that a
    half-transparent surface is not fused darker (or lighter) than it is. 2DGS fuses the
    composited colour; where alpha is near 1 the two agree.
    """
    depth = render.depth_median if config.depth is FusedDepth.MEDIAN else render.depth_expected
    depth = np.where(render.alpha >= config.min_alpha, depth, 0.0).astype(np.float32)
    alpha = render.alpha[..., None]
    behind = (1.0 - alpha) * np.asarray(background, dtype=np.float32)
    surface = (render.rgb - behind) / np.maximum(alpha, 1e-6)
    return DepthView(camera=camera, depth=depth, rgb=np.clip(surface, 0.0, 1.0))


def extract_mesh(views: Sequence[DepthView], config: MeshConfig) -> ExtractedMesh:
    """Fuse `views` and keep the large components.

    Raises:
        ValueError: no view has valid depth (and `config.depth_max` is unset).
    """
    params = derive_tsdf_params([v.depth for v in views], config)
    fused = fuse_tsdf(views, params)
    mesh = keep_large_components(
        fused,
        max_clusters=config.max_clusters,
        min_triangles=config.min_cluster_triangles,
        min_fraction=config.min_cluster_fraction,
    )
    return ExtractedMesh(mesh=mesh, params=params, fused_triangles=fused.num_triangles)
