"""`config.mesh`: TSDF fusion of rendered depth and the cleaning of the fused surface."""

from __future__ import annotations

from enum import Enum

from pydantic import BaseModel, ConfigDict, Field


class FusedDepth(str, Enum):
    """Which rendered depth is fused.

    MEDIAN: the depth where transmittance first drops to 0.5 (2DGS `depth_ratio=1`, used for its
    bounded-scene meshes): sharp, no floaters blended in. EXPECTED: the alpha-weighted mean depth
    (`depth_ratio=0`, 2DGS's unbounded setting): smoother, biased at depth edges.
    """

    MEDIAN = "median"
    EXPECTED = "expected"


class MeshConfig(BaseModel):
    """Mesh extraction settings (2DGS `mesh_utils.GaussianExtractor` defaults unless noted)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    depth: FusedDepth = Field(FusedDepth.MEDIAN, description="Rendered depth that is fused.")
    voxel_size: float | None = Field(
        None,
        gt=0,
        description="TSDF voxel edge in scene units; None derives it as depth_max / resolution.",
    )
    resolution: int = Field(
        1024,
        ge=16,
        description="Voxels across the depth range when voxel_size is derived (2DGS mesh_res=1024).",
    )
    sdf_trunc_voxels: float = Field(
        5.0, gt=1.0, description="TSDF truncation distance in voxels (2DGS: sdf_trunc = 5 * voxel_size)."
    )
    depth_max: float | None = Field(
        None,
        gt=0,
        description=(
            "Depths beyond this are not fused; None derives it from the rendered depth "
            "(depth_percentile times depth_margin)."
        ),
    )
    # 2DGS derives depth_trunc from the camera radius (2 x radius); sparse indoor views sit close
    # together, so their radius says little about the room: we take it from the rendered depth.
    depth_percentile: float = Field(
        99.0, gt=0, le=100, description="Percentile of valid rendered depth that sets depth_max."
    )
    depth_margin: float = Field(1.05, ge=1.0, description="Factor on that percentile.")
    min_alpha: float = Field(
        0.5,
        ge=0,
        le=1,
        description="Pixels whose accumulated opacity is below this are not fused (empty space).",
    )
    max_clusters: int = Field(
        50, ge=1, description="Keep at most this many connected components (2DGS post_process_mesh: 50)."
    )
    min_cluster_triangles: int = Field(
        50, ge=0, description="Drop components with fewer triangles (2DGS post_process_mesh: 50)."
    )
    min_cluster_fraction: float = Field(
        0.02,
        ge=0,
        le=1,
        description="Drop components smaller than this fraction of the largest one (ours, not 2DGS).",
    )
    preview_width: int = Field(640, ge=16, description="Width of renders/mesh_preview.png in pixels.")
