"""`config.planes`: per-view plane masks, global 3D planes, RANSAC fitting, plane-aware depth.

Defaults follow the G4Splat paper (Ni et al., ICLR 2026, Sec. 3.1 and App. A) and its released
code (`2d-gaussian-splatting/planes/`: `plane_excavator.py`, `merge_global_3Dplane.py`,
`refine_depth_with_planes.py`); where the two differ, or where we add a test the code lacks,
the field description says so. Thresholds in metres apply as given on metric scenes and are
multiplied by the scene's unit scale otherwise (`planes.stage.scene_unit_scale`).
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from g4splat.layout.config import LayoutConfig


class SegmentationBackend(str, Enum):
    """Where the instance masks that cut normal clusters into planes come from.

    SUPERPIXEL: Felzenszwalb's graph-based segmentation of colour and normals (scikit-image),
    no weights. SAM: Segment Anything through transformers, from `<weights_dir>/sam/` (the
    paper's choice); an error without that folder.
    """

    SUPERPIXEL = "superpixel"
    SAM = "sam"


class NormalClusterConfig(BaseModel):
    """k-means of a view's normal map and the cleaning of each cluster (plane_excavator.py)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    initial_clusters: int = Field(8, ge=1, description="k of the k-means on the normals (code: 8).")
    kept_clusters: int = Field(
        6,
        ge=1,
        description="Only this many largest clusters are kept, counted after merging (code: 6, "
        "counted before merging, which drops fragments of a direction k-means split).",
    )
    merge_cosine: float = Field(
        0.95,
        ge=-1.0,
        le=1.0,
        description="Kept clusters whose centres have a cosine above this are merged (code: 0.95).",
    )
    kmeans_iterations: int = Field(30, ge=1, description="Lloyd iterations of the k-means.")
    kmeans_samples: int = Field(
        20_000,
        ge=16,
        description="The k-means is fitted on at most this many valid pixels (seeded sample); every "
        "pixel is then assigned to its nearest centre.",
    )
    normal_smoothing: float = Field(
        8.0,
        ge=0.0,
        description="Standard deviation, in pixels at reference_side (scaled with the longer side), of the Gaussian that smooths "
        "the normal map before clustering (0: none). Ours, not the paper's: the paper's normals "
        "come from a learned estimator; normals of stereo-based charts carry texture-copy ripples "
        "that split one wall into many clusters.",
    )
    median_blur: int = Field(
        3,
        ge=1,
        description="Side of the median filter applied to each cluster mask, in pixels at "
        "reference_side (code: 3; the released code computes the blurred mask but thresholds "
        "the unblurred one).",
    )
    opening: int = Field(
        9, ge=1, description="Side of the square morphological opening, in pixels at reference_side (code: 9x9)."
    )
    reference_side: int = Field(
        640,
        ge=1,
        description="Filter sizes are given for images whose longer side is this (the 640x480 "
        "frames G4Splat works on); larger images scale them up, smaller ones keep them.",
    )
    min_plane_fraction: float = Field(
        0.01,
        gt=0.0,
        lt=1.0,
        description="Components and planes smaller than this fraction of the image are dropped "
        "(paper and the code's main(): 1%; the class default is 0.4%).",
    )
    max_planes: int = Field(100, ge=1, description="At most this many planes per view (code: 100).")


class SuperpixelConfig(BaseModel):
    """Felzenszwalb segmentation of [colour, normal_weight x normal] per pixel."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    scale: float = Field(
        500.0,
        gt=0.0,
        description="Felzenszwalb's k: larger gives larger segments. Ours: segments that hold whole "
        "walls of the procedural rooms, as SAM's masks do.",
    )
    sigma: float = Field(1.0, ge=0.0, description="Gaussian pre-smoothing in pixels.")
    min_size_fraction: float = Field(
        0.002,
        gt=0.0,
        lt=1.0,
        description="Segments smaller than this fraction of the image are merged into a neighbour.",
    )
    colour_weight: float = Field(
        0.2,
        ge=0.0,
        description="RGB in [0, 1] enters the feature with this weight: low, so that a patterned "
        "wallpaper stays one segment while a change of material still cuts.",
    )
    normal_weight: float = Field(
        1.0,
        ge=0.0,
        description="Normals (unit vectors, camera frame) enter the feature with this weight beside "
        "RGB in [0, 1], so a crease between two walls of one colour still separates them.",
    )
    max_side: int = Field(
        320,
        ge=16,
        description="Segmentation runs with the longer side at most this many pixels; labels are "
        "upsampled (nearest) to the image.",
    )


class SamConfig(BaseModel):
    """SAM automatic mask generation (Kirillov et al., ICCV 2023) as G4Splat uses it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    points_per_side: int = Field(
        16,
        ge=1,
        description="A points_per_side^2 grid of single-point prompts (G4Splat: 256 prompts; its "
        "code draws them uniformly at random, we use SAM's grid so that runs repeat).",
    )
    points_per_batch: int = Field(64, ge=1, description="Prompts decoded at once (memory only).")
    pred_iou_threshold: float = Field(
        0.88, ge=0.0, le=1.0, description="Masks whose predicted IoU is below this are dropped (SAM: 0.88)."
    )
    stability_threshold: float = Field(
        0.85,
        ge=0.0,
        le=1.0,
        description="Masks whose stability score (IoU of the mask at logit thresholds +-offset) is "
        "below this are dropped (G4Splat: 0.85; SAM's default 0.95).",
    )
    stability_offset: float = Field(1.0, gt=0.0, description="Logit offset of the stability score (SAM: 1).")
    box_nms_threshold: float = Field(
        0.8, gt=0.0, le=1.0, description="Box IoU above which the lower-scored mask is suppressed (0.8)."
    )


class MergeConfig(BaseModel):
    """Association of local planes with scene points and their merging into global planes."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    depth_tolerance: float = Field(
        0.01,
        gt=0.0,
        description="A scene point belongs to a pixel only if its depth is within this fraction of "
        "that view's depth there (occlusion test; the code uses 1 cm absolute above the nearest "
        "projected point).",
    )
    overlap_threshold: float = Field(
        0.5,
        gt=0.0,
        le=1.0,
        description="Two planes share enough points when |A and B| / min(|A|, |B|) exceeds this "
        "(code: 0.5 of either set).",
    )
    max_normal_angle: float = Field(
        20.0,
        gt=0.0,
        le=90.0,
        description="Degrees; planes whose normals differ more do not merge. The released code has "
        "no normal test, so walls meeting at a corner could merge through their shared points.",
    )
    max_offset: float = Field(
        0.05,
        gt=0.0,
        description="Metres; planes merge only if each centroid lies within this of the other plane "
        "(ours: parallel surfaces a table-height apart must stay apart).",
    )
    points_per_view: int = Field(
        40_000,
        ge=100,
        description="Each view contributes at most this many of its chart pixels (regular stride) "
        "to the scene points used for association.",
    )


class FitConfig(BaseModel):
    """RANSAC and the regularised refit of each global plane (refine_depth_with_planes.py)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    residual: float = Field(0.01, gt=0.0, description="Metres; RANSAC inlier distance (code: 0.01).")
    trials: int = Field(1000, ge=1, description="RANSAC hypotheses (code: 1000).")
    min_views: int = Field(
        2,
        ge=1,
        description="Only pixels whose point is seen by at least this many views (itself included) "
        "feed the fit (code: visibility > 0.5).",
    )
    min_points: int = Field(
        20, ge=3, description="Members with fewer usable pixels are left out of the fit (code: 20)."
    )
    max_points: int = Field(
        50_000, ge=100, description="The fit uses at most this many points per plane (seeded sample)."
    )
    normal_prior_weight: float = Field(
        1.0,
        ge=0.0,
        description="Weight of the members' mean normal in the refit, relative to the points' "
        "spread: 0 is plain least squares, 1 tilts the fit halfway toward the prior. The code "
        "minimises MSE + 1.0 x (1 - |cos|)^2 in m^2, which in practice returns the prior.",
    )
    refit_rounds: int = Field(
        2, ge=1, description="Refit, recollect inliers within the residual, refit again this many times."
    )
    score_points: int = Field(
        4096,
        ge=3,
        description="RANSAC hypotheses are counted on a seeded sample of this many points (speed; "
        "the inliers of the winner are then taken from all points).",
    )


class PlaneDepthConfig(BaseModel):
    """Depth from ray/plane intersection inside plane masks, and what fills the rest."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    min_ray_cosine: float = Field(
        0.05,
        gt=0.0,
        lt=1.0,
        description="Pixels whose ray meets the plane at |cos| below this (grazing, within about 3 "
        "degrees of parallel) get no plane depth (NaN).",
    )
    max_depth_ratio: float = Field(
        3.0,
        gt=1.0,
        description="A plane depth more than this times (or less than 1 / this times) the chart "
        "depth at the pixel is rejected as a wrong plane (NaN then chart depth).",
    )
    min_visible_views: int = Field(
        2,
        ge=1,
        description="Non-plane pixels seen by at least this many views (itself included) keep the "
        "chart depth; the others take the initial depth aligned to the plane depth.",
    )
    min_alignment_pixels: int = Field(
        100, ge=2, description="Fewer plane pixels than this: the initial depth is aligned on chart pixels."
    )
    # Not in the paper (its monocular depth leaves no holes); ours, measured on the living and
    # office rooms (cpu preset, weight-free stereo): see planes.near_measured.
    near_measured_distance: float = Field(
        0.025,
        ge=0.0,
        description="FILLED pixels within this fraction of the image's longer side (16 px at 640) of a "
        "measured pixel of their own fine superpixel supervise (NEAR_MEASURED); 0 turns it off. "
        "Living room: +3 to +13 points of supervised pixels per view at 2-7 % mean AbsRel; office: "
        "+1 to +20 points at 4-15 %; twice 16 px added 2-6 points more at up to 18 %.",
    )
    near_measured_min_share: float = Field(
        0.3,
        ge=0.0,
        le=1.0,
        description="... when the superpixel is measured on at least this share of its pixels (at 0.05 "
        "a mostly bare superpixel spanning the dresser and the wall behind it, living view 0070, took "
        "44 % off depth) ...",
    )
    near_measured_min_pixels: int = Field(50, ge=1, description="... and on at least this many.")
    near_measured_superpixel_scale: float = Field(
        150.0,
        gt=0.0,
        description="Felzenszwalb's k of those superpixels (colour only): the layout's scale, finer than "
        "the plane masks' whole walls.",
    )


class PlanesConfig(BaseModel):
    """The planes stage."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    resolution: int = Field(
        640,
        ge=16,
        description="Masks, fits and plane-aware depth are computed with the image's longer side "
        "at most this (G4Splat: its 640x480 inputs); the charts are resampled to it.",
    )
    segmentation: SegmentationBackend = Field(
        SegmentationBackend.SUPERPIXEL, description="Instance masks that cut normal clusters (see SegmentationBackend)."
    )
    weights_dir: Path | None = Field(
        None,
        description="Folder of model weights; SAM reads <weights_dir>/sam/ (a transformers "
        "save_pretrained folder of SamModel and SamProcessor). A job fills it from the service settings ($G4SPLAT_WEIGHTS_DIR) when unset.",
    )
    normal_clusters: NormalClusterConfig = Field(default_factory=NormalClusterConfig)
    superpixel: SuperpixelConfig = Field(default_factory=SuperpixelConfig)
    sam: SamConfig = Field(default_factory=SamConfig)
    merge: MergeConfig = Field(default_factory=MergeConfig)
    fit: FitConfig = Field(default_factory=FitConfig)
    depth: PlaneDepthConfig = Field(default_factory=PlaneDepthConfig)
    layout: LayoutConfig = Field(
        default_factory=LayoutConfig, description="Single-view room structure for views stereo left bare."
    )
    assumed_view_depth: float = Field(
        2.5,
        gt=0.0,
        description="Metres; on scenes without metric scale, metre thresholds are multiplied by "
        "the training views' median depth / this (a room seen from inside).",
    )

    @model_validator(mode="after")
    def _check(self) -> PlanesConfig:
        c = self.normal_clusters
        if c.kept_clusters > c.initial_clusters:
            raise ValueError("planes.normal_clusters.kept_clusters must not exceed initial_clusters")
        if c.median_blur % 2 == 0:
            raise ValueError(f"planes.normal_clusters.median_blur must be odd, got {c.median_blur}")
        return self
