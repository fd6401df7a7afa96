"""`config.depth_init`: which depth backend runs, its settings, and the alignment to sparse points.

G4Splat (via MAtCha) starts from Depth Anything V2 disparity. The plane-sweep stereo backend is
ours, for machines without those weights; its numbers are not from a paper, and each field says
why it has its value.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator


class DepthBackendKind(str, Enum):
    """Which estimator gives the initial depth.

    AUTO: Depth Anything V2 when `<weights_dir>/depth_anything_v2/` exists, else MVS (with a
    note in the manifest). DEPTH_ANYTHING_V2: the network, an error without its weights.
    MVS: plane-sweep stereo over the training views, no weights.
    """

    AUTO = "auto"
    DEPTH_ANYTHING_V2 = "depth_anything_v2"
    MVS = "mvs"


class DepthAnythingSettings(BaseModel):
    """Depth Anything V2 inference (Yang et al., NeurIPS 2024; code DepthAnything/Depth-Anything-V2)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    input_size: int = Field(
        518,
        ge=14,
        description="The shorter image side is resized to at least this, keeping the aspect ratio "
        "(the original `image2tensor`: Resize(518, 518, keep_aspect_ratio, lower_bound)). The "
        "Hugging Face processor's default instead fits the longer side for small images.",
    )
    multiple_of: int = Field(
        14, ge=1, description="Both network input sides are multiples of this (the ViT patch size)."
    )


class MvsConfig(BaseModel):
    """Plane-sweep multi-view stereo (fronto-parallel planes, NCC, winner-take-all)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    resolution: int = Field(
        320,
        ge=16,
        description="Stereo runs with the longer image side at most this many pixels; the depth is "
        "upsampled to the input size afterwards.",
    )
    num_planes: int = Field(
        96,
        ge=3,
        description="Depth hypotheses, uniform in inverse depth between the near and far bounds.",
    )
    num_sources: int = Field(4, ge=1, description="Source views matched against each reference view.")
    best_k: int = Field(
        2,
        ge=1,
        description="Matching score of a plane = mean NCC of its best this-many sources among those "
        "that see the pixel, so that a source seeing an occluder does not veto the correct plane.",
    )
    window: int = Field(7, ge=3, description="Side of the NCC window in pixels (odd).")
    min_texture_std: float = Field(
        0.01,
        ge=0.0,
        description="Reference pixels whose grey-level standard deviation over the window is below "
        "this (grey in [0, 1]) are textureless: NCC is undefined there and they get no depth.",
    )
    min_ncc: float = Field(
        0.3, ge=-1.0, le=1.0, description="Pixels whose aggregated NCC peak is below this get no depth."
    )
    ambiguity_exclusion: int = Field(
        2,
        ge=1,
        description="The second-best peak of the ratio test is sought at least this many planes "
        "away from the best one.",
    )
    range_percentiles: tuple[float, float] = Field(
        (2.0, 98.0), description="Depth range from these percentiles of the view's sparse-point depths."
    )
    range_margin: float = Field(
        0.3,
        ge=0.0,
        lt=1.0,
        description="The range is widened to [near * (1 - m), far * (1 + m)]: sparse points rarely "
        "reach the nearest furniture or the farthest wall.",
    )
    max_view_angle: float = Field(
        75.0,
        gt=0.0,
        le=180.0,
        description="Degrees; sources whose optical axis turns further from the reference's are not used.",
    )
    min_baseline_ratio: float = Field(
        0.02,
        ge=0.0,
        description="Sources closer than this x median scene depth to the reference have too short a "
        "baseline to triangulate and are not used.",
    )
    consistency_pixels: float = Field(
        1.0,
        gt=0.0,
        description="Geometric check: reference pixel -> source -> back must land within this many "
        "pixels (at the stereo resolution) ...",
    )
    consistency_relative_depth: float = Field(
        0.02,
        gt=0.0,
        description="... and its depth within this relative difference. MVSNet uses 0.01; a CPU-sized "
        "sweep's plane spacing (about 2% of depth with 64 planes over a 3x range) makes that drop "
        "a third of the correct pixels.",
    )
    min_consistent_sources: int = Field(
        1,
        ge=0,
        description="Pixels consistent with fewer source depth maps than this are dropped (0 disables the check).",
    )
    plane_chunk: int = Field(
        16, ge=1, description="Planes evaluated at once; bounds memory to chunk x sources x pixels."
    )

    @model_validator(mode="after")
    def _check(self) -> MvsConfig:
        if self.window % 2 == 0:
            raise ValueError(f"mvs.window must be odd, got {self.window}")
        lo, hi = self.range_percentiles
        if not 0.0 <= lo < hi <= 100.0:
            raise ValueError(f"mvs.range_percentiles must satisfy 0 <= lo < hi <= 100, got {self.range_percentiles}")
        return self


class AlignmentConfig(BaseModel):
    """Scale and shift of an estimate's disparity fitted to the sparse points a view sees."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    iterations: int = Field(
        6, ge=1, description="Trimmed least-squares rounds; each refits on the points it trusts."
    )
    trim_fraction: float = Field(
        0.2,
        ge=0.0,
        lt=0.9,
        description="Each round drops this fraction of points with the largest relative residual.",
    )
    inlier_threshold: float = Field(
        0.1,
        gt=0.0,
        description="Points whose aligned depth is off by more than this relative error are outliers "
        "(reported, and left out of the last fit).",
    )
    min_points: int = Field(
        8, ge=2, description="Fewer usable points than this: the view keeps an unaligned estimate and a note says so."
    )
    zbuffer_cell: int = Field(
        8,
        ge=1,
        description="Occlusion test of projected sparse points: a point is hidden when another point "
        "in the same cell of this many pixels is nearer by more than `zbuffer_tolerance`.",
    )
    zbuffer_tolerance: float = Field(
        0.1, ge=0.0, description="Relative depth slack of that occlusion test."
    )
    min_disparity_ratio: float = Field(
        0.05,
        gt=0.0,
        description="Aligned disparities below this x the median point disparity (depths beyond "
        "20 x median) are invalid: at the far end a disparity fit says little.",
    )


class DepthInitConfig(BaseModel):
    """The depth_init stage."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    backend: DepthBackendKind = Field(DepthBackendKind.AUTO, description="Depth estimator (see DepthBackendKind).")
    weights_dir: Path | None = Field(
        None,
        description="Folder of model weights; Depth Anything V2 reads <weights_dir>/depth_anything_v2/ "
        "(a Hugging Face save_pretrained folder). A job fills it from the service settings ($G4SPLAT_WEIGHTS_DIR) when unset.",
    )
    depth_anything: DepthAnythingSettings = Field(default_factory=DepthAnythingSettings)
    mvs: MvsConfig = Field(default_factory=MvsConfig)
    alignment: AlignmentConfig = Field(default_factory=AlignmentConfig)
