"""`config.poses`: view selection, structure-from-motion for unposed input, the up direction
and scale of the scene, and the triangulation of initial points from known poses."""

from __future__ import annotations

from enum import Enum

from pydantic import BaseModel, ConfigDict, Field


class FeatureMatchingConfig(BaseModel):
    """COLMAP SIFT extraction and matching, shared by triangulation and SfM.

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
    num_threads: int = Field(-1, description="Threads for extraction and matching (-1: all cores).")
    guided_matching: bool = Field(
        False,
        description="After a pair's two-view geometry is verified, match again along its epipolar lines "
        "(COLMAP's guided matching; COLMAP: false).",
    )


class WideBaselineConfig(BaseModel):
    """The second try of triangulation when the first leaves too few points: more features, a
    lower detection threshold, fewer inliers per pair and epipolar-guided matching, so that
    training views from different corners of a room (little overlap, wide baselines) still give
    points. Ours; the paper's captures overlap."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="Retry when the first try leaves fewer than poses.min_points.")
    max_num_features: int = Field(16384, ge=64, description="SIFT features per image on the retry.")
    peak_threshold: float = Field(0.004, gt=0, description="SIFT peak threshold on the retry.")
    min_num_inliers: int = Field(10, ge=4, description="Inlier matches for a verified pair on the retry.")


class TriangulationConfig(FeatureMatchingConfig):
    """Point triangulation with fixed poses, after exhaustive matching (every pair)."""

    wide_baseline: WideBaselineConfig = Field(
        default_factory=WideBaselineConfig, description="The retry when too few points triangulate."
    )
    max_reprojection_error: float = Field(
        4.0, gt=0, description="Pixels; observations above it are filtered out (COLMAP mapper: 4)."
    )
    min_triangulation_angle: float = Field(
        1.5, gt=0, description="Degrees; points seen under smaller angles are dropped (COLMAP mapper: 1.5)."
    )
    min_track_length: int = Field(2, ge=2, description="Keep points observed in at least this many views.")


class SfmCameraModel(str, Enum):
    """COLMAP camera model estimated for unposed images (distortion is removed afterwards)."""

    SIMPLE_PINHOLE = "SIMPLE_PINHOLE"
    PINHOLE = "PINHOLE"
    SIMPLE_RADIAL = "SIMPLE_RADIAL"
    RADIAL = "RADIAL"
    OPENCV = "OPENCV"


class SfmConfig(FeatureMatchingConfig):
    """Poses of unposed images: COLMAP incremental mapping (pycolmap), the best model kept."""

    camera_model: SfmCameraModel = Field(
        SfmCameraModel.SIMPLE_RADIAL, description="Camera model (COLMAP: SIMPLE_RADIAL)."
    )
    shared_intrinsics: bool = Field(
        True,
        description="Images of one size share one camera (a video, or photos from one device at one "
        "zoom); COLMAP's default gives each image without EXIF focal length its own.",
    )
    focal_length_factor: float = Field(
        1.2,
        gt=0,
        description="Focal length prior, in units of the longer image side, for images without EXIF "
        "focal length (COLMAP: 1.2, a 45 degree field of view; phones and webcams are nearer 0.8).",
    )
    mapping_attempts: int = Field(
        3,
        ge=1,
        description="Incremental mapping runs with different seeds on the same matches; the model "
        "registering most images wins, then the lowest reprojection error. Self-calibration from a "
        "poor initial pair can converge to a wrong focal length; a restart rarely repeats it.",
    )
    exhaustive_max_images: int = Field(
        40,
        ge=2,
        description="Up to this many images every pair is matched; more are matched sequentially in "
        "natural name order, plus loop-closure pairs from image retrieval.",
    )
    sequential_overlap: int = Field(
        10, ge=1, description="Each image is matched with this many following ones (COLMAP: 10)."
    )
    quadratic_overlap: bool = Field(
        True, description="Also match the images 2^k ahead, k < sequential_overlap (COLMAP: true)."
    )
    loop_detection: bool = Field(
        True, description="In sequential matching, add pairs of similar images far apart in the sequence."
    )
    loop_detection_period: int = Field(
        10, ge=1, description="Every this many images one is a loop-closure query (COLMAP: 10)."
    )
    loop_detection_num_images: int = Field(
        50, ge=1, description="Most similar images matched with each query (COLMAP: 50)."
    )
    vocabulary_size: int = Field(
        256,
        ge=8,
        description="Visual words of the retrieval vocabulary, clustered from this scene's own "
        "descriptors (COLMAP uses a pre-trained vocabulary tree, which is not shipped).",
    )
    min_num_matches: int = Field(
        15, ge=4, description="Verified matches for a pair to be used by the mapper (COLMAP: 15)."
    )
    max_reprojection_error: float = Field(
        4.0, gt=0, description="Pixels; observations above it are filtered out (COLMAP mapper: 4)."
    )
    min_triangulation_angle: float = Field(
        1.5, gt=0, description="Degrees; points seen under smaller angles are dropped (COLMAP mapper: 1.5)."
    )
    min_registered_images: int = Field(3, ge=2, description="Fewer registered images than this is an error.")
    point_min_training_views: int = Field(
        1,
        ge=1,
        description="SfM points handed on must be observed by this many training views: 1 keeps every "
        "point a training view sees (triangulated with the help of all registered images), 2 only "
        "those the training views alone could triangulate (few, when --views picks spread views).",
    )


class SceneFrameConfig(BaseModel):
    """The up direction (from the dominant planes of the sparse points) and the scale of a scene
    whose units are unknown. Engineering choices, not from the papers."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    plane_inlier_ratio: float = Field(
        0.01,
        gt=0,
        description="RANSAC inlier distance of a plane as a fraction of the median "
        "camera-to-point distance (2 cm at 2 m).",
    )
    ransac_iterations: int = Field(1000, ge=10, description="Plane hypotheses tried per plane.")
    max_planes: int = Field(4, ge=1, description="Dominant planes extracted (floor, walls, ...).")
    min_plane_fraction: float = Field(
        0.05, gt=0, le=1, description="A dominant plane holds at least this fraction of the points."
    )
    max_tilt_degrees: float = Field(
        35.0,
        gt=0,
        lt=45,
        description="A plane counts as horizontal (vertical) when its normal is within this angle of "
        "(perpendicular to) the mean camera up; handheld cameras pitch by tens of degrees.",
    )
    camera_up_weight: float = Field(
        0.01,
        ge=0,
        description="Weight of the mean camera up against the planes (relative to all their inliers); "
        "it only settles the directions the planes leave free.",
    )
    typical_depth_m: float = Field(
        2.0,
        gt=0,
        description="Assumed median camera-to-point distance of an indoor capture, in metres: an "
        "unscaled scene's median depth divided by it gives scene units per metre.",
    )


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
    sfm: SfmConfig = Field(default_factory=SfmConfig, description="Poses of unposed input.")
    frame: SceneFrameConfig = Field(default_factory=SceneFrameConfig, description="Up direction and scale.")
