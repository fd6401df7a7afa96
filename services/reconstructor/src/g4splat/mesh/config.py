"""`config.mesh`: surface extraction from rendered depth (and normals) and its cleaning."""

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


class SurfaceMethod(str, Enum):
    """How the surface is extracted from the rendered training views.

    TSDF: TSDF fusion of the rendered depth, every pixel with the same weight (2DGS).
    TSDF_NORMAL: the same fusion with each pixel weighted by |n . ray| of its rendered normal, so
        that grazing samples (the noisiest in depth) count less; pixels below `min_ray_cosine` are
        not fused.
    POISSON: Open3D's screened Poisson reconstruction of the oriented points the rendered depth and
        normals back-project to, with low-density vertices trimmed and the result cropped to the
        points' bounding box.
    """

    TSDF = "tsdf"
    TSDF_NORMAL = "tsdf_normal"
    POISSON = "poisson"


class MeshConfig(BaseModel):
    """Mesh extraction settings (2DGS `mesh_utils.GaussianExtractor` defaults unless noted)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    surface: SurfaceMethod = Field(SurfaceMethod.TSDF, description="Surface extraction method.")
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
    weight_levels: int = Field(
        4,
        ge=1,
        description=(
            "TSDF_NORMAL: |n . ray| is quantised to this many levels; a view is integrated once per "
            "level, each pass with the pixels at or above it (ScalableTSDFVolume takes no per-pixel "
            "weight, but each integration adds weight 1 where the pixel is valid)."
        ),
    )
    min_ray_cosine: float = Field(
        0.1, ge=0, lt=1, description="TSDF_NORMAL: pixels with |n . ray| below this are not fused."
    )
    # Measured on the living and office rooms (cpu preset): depth 9 on points averaged over
    # 2 voxels matched depth 10 on 1-voxel points in Chamfer, F-score and normals, at half the
    # triangles and time; trimming at 0.01 rather than 0.05 lowered Chamfer on both.
    poisson_depth: int = Field(
        9, ge=4, le=14, description="POISSON: octree depth (cells across the points' extent: 2^depth)."
    )
    poisson_density_quantile: float = Field(
        0.01,
        ge=0,
        lt=1,
        description="POISSON: vertices whose sample density is below this quantile are dropped.",
    )
    poisson_point_voxels: float = Field(
        2.0,
        ge=0,
        description=(
            "POISSON: back-projected points are averaged on a grid of this many TSDF voxels "
            "(voxel_size as derived above; 0 keeps every pixel)."
        ),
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
    # Ours: on the living room (cpu preset) 12.6 % of the mesh's area lay a median 47 cm under the
    # floor (a view whose floor nothing supervised rendered it too far).
    floor_crop_margin_m: float | None = Field(
        0.15,
        ge=0,
        description="Triangles whose centroid lies more than this many metres under the measured floor "
        "(work/planes/room.json: a global floor plane or measured floor pixels) are removed; None "
        "keeps them. Beyond the floor estimate's own error (6.7 cm on the living room).",
    )
    preview_width: int = Field(640, ge=16, description="Width of renders/mesh_preview.png in pixels.")
