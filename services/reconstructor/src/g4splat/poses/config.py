"""`config.poses`: view selection and the triangulation of initial points from known poses."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class TriangulationConfig(BaseModel):
    """COLMAP SIFT extraction, exhaustive matching and point triangulation with fixed poses.

    Defaults are COLMAP's (pycolmap 4.2) unless noted.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_image_size: int = Field(
        1600, ge=64, description="Images are downscaled so their longer side is at most this (COLMAP: 3200)."
    )
    max_num_features: int = Field(8192, ge=64, description="SIFT features per image (COLMAP: 8192).")
    peak_threshold: float = Field(
        0.0066666666666666671,
        gt=0,
        description="SIFT peak threshold (COLMAP: 0.02 / octave_resolution); lower finds more features "
        "on weak texture.",
    )
    max_ratio: float = Field(0.8, gt=0, le=1, description="Lowe ratio test threshold (COLMAP: 0.8).")
    min_num_inliers: int = Field(15, ge=4, description="Inlier matches for a verified pair (COLMAP: 15).")
    max_reprojection_error: float = Field(
        4.0, gt=0, description="Pixels; observations above it are filtered out (COLMAP mapper: 4)."
    )
    min_triangulation_angle: float = Field(
        1.5, gt=0, description="Degrees; points seen under smaller angles are dropped (COLMAP mapper: 1.5)."
    )
    min_track_length: int = Field(2, ge=2, description="Keep points observed in at least this many views.")
    num_threads: int = Field(-1, description="Threads for extraction and matching (-1: all cores).")


class PosesConfig(BaseModel):
    """Which views train and test, and where initial points come from."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    views: int | None = Field(
        None,
        ge=1,
        description="Training views: split-N.json when the scene has it, else N spread views "
        "(farthest-point sampling of camera centres and directions); None uses split.json or all.",
    )
    max_test_views: int | None = Field(
        None, ge=0, description="Render at most this many test views (evenly chosen); None renders all."
    )
    min_points: int = Field(
        100, ge=3, description="Fewer initial points than this is an error (the scene lacks texture or overlap)."
    )
    triangulation: TriangulationConfig = Field(default_factory=TriangulationConfig)
