"""`config.generative`: G4Splat's generative loop (visibility grid, new cameras, selection, inpainting).

Defaults follow the G4Splat paper (Ni et al., ICLR 2026, Sec. 3.3 and App. A); where the
released code differs the field description says so.
"""

from __future__ import annotations

from enum import Enum

from pydantic import BaseModel, ConfigDict, Field, model_validator


class CameraObjective(str, Enum):
    """How a candidate position for a plane's camera is scored.

    PAPER: share of the plane's points in view + |cos(view, normal)| - distance / scene scale.
    REFERENCE: |cos(view, normal)| + exp(-|d - d*| / d*), d* the distance at which the plane
    fills the field of view (the released code's scoring).
    """

    PAPER = "paper"
    REFERENCE = "reference"


class MaskSource(str, Enum):
    """Which pixels of a rendered novel view count as seen (kept) and which get inpainted.

    VISIBILITY: the visibility grid along each pixel's ray, and alpha (G4Splat).
    ALPHA: the rendered alpha alone (the `gp` and `pm_gp` ablation rows).
    """

    VISIBILITY = "visibility"
    ALPHA = "alpha"


class CameraSource(str, Enum):
    """Where the candidate novel cameras come from.

    PLANES_AND_ELLIPSE: plane-aware cameras first, then the elliptical path (G4Splat).
    ELLIPSE: the GenFusion elliptical path alone.
    """

    PLANES_AND_ELLIPSE = "planes_and_ellipse"
    ELLIPSE = "ellipse"


class LoopTraining(str, Enum):
    """How each loop trains on the enlarged view set: continue the surfels, or start again."""

    FINETUNE = "finetune"
    RETRAIN = "retrain"


class GenerativeConfig(BaseModel):
    """Settings of the generative loop; each paper number is a field with the paper's value."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    loops: int = Field(3, ge=0, description="Generative loops run after the first training (paper: 3).")
    grid_resolution: int = Field(
        256, ge=2, description="Voxels of the visibility grid along the scene's longest side (paper: 256)."
    )
    max_grid_voxels: int = Field(
        256**3,
        ge=8,
        description="Memory cap on X*Y*Z of the visibility grid; the resolution shrinks until the grid fits.",
    )
    grid_margin: float = Field(
        0.05,
        ge=0.0,
        description="The grid's bounds (from the training depth maps) are padded by this fraction of "
        "their extent on each side.",
    )
    drop_last_samples: int = Field(
        3,
        ge=0,
        description="The last samples of each pixel's ray are not tested against the grid: they lie in "
        "the surface's own voxel, which may be seen only from behind (released code drops them too).",
    )
    alpha_threshold: float = Field(
        0.99,
        ge=0.0,
        le=1.0,
        description="A rendered pixel counts as seen only where its alpha exceeds this.",
    )
    width: int = Field(512, ge=1, description="Width of the rendered novel views in pixels (paper: 512).")
    height: int = Field(512, ge=1, description="Height of the rendered novel views in pixels (paper: 512).")
    fov_degrees: tuple[float, ...] = Field(
        (80.0, 80.0, 100.0),
        min_length=1,
        description="Horizontal field of view of the novel cameras per loop, degrees; loops beyond the "
        "list use its last value (paper: 80, 80, 100).",
    )
    views_per_loop: int = Field(10, ge=1, description="At most this many novel views are inpainted per loop.")
    inpaint_steps: int | None = Field(
        None,
        ge=1,
        description="Denoising steps of the diffusion inpainters; None: each backend's own (See3D and SEVA: 50).",
    )
    min_invisible: float = Field(
        0.05,
        ge=0.0,
        le=1.0,
        description="A candidate with a smaller unseen fraction adds too little and is dropped.",
    )
    max_invisible: float = Field(
        0.6,
        ge=0.0,
        le=1.0,
        description="A candidate with a larger unseen fraction gives the inpainter too little context and is dropped.",
    )
    max_covisibility: float = Field(
        0.9,
        ge=0.0,
        le=1.0,
        description="A candidate whose covisibility with an already kept view exceeds this is dropped.",
    )
    max_planes: int = Field(
        10, ge=0, description="The largest global planes (by point count) that each get a plane-aware camera."
    )
    position_candidates: int = Field(
        2048,
        ge=1,
        description="Visible voxel centres scored as positions of each plane's camera (seeded subsample).",
    )
    camera_objective: CameraObjective = Field(
        CameraObjective.PAPER, description="Scoring of plane-aware camera positions (see CameraObjective)."
    )
    ellipse_views: int = Field(
        24, ge=0, description="Candidate cameras on the GenFusion elliptical path around the scene centre."
    )
    ellipse_scale: float = Field(
        0.5,
        gt=0.0,
        description="Semi-axes of the elliptical path as a fraction of the scene's horizontal half-extent.",
    )
    generated_rgb_weight: float = Field(
        0.01,
        ge=0.0,
        description="Weight of the RGB loss of generated views relative to the input views (released code: 0.01).",
    )
    loop_training: LoopTraining = Field(
        LoopTraining.RETRAIN,
        description="Each loop continues the surfels or trains new ones from scratch (the released code "
        "retrains; the paper says fine-tune). Measured on the procedural living room (cpu budget, one "
        "seed, the same first training): retraining 2000 iterations a loop gave Chamfer 43.8 cm and "
        "test-depth AbsRel 0.204 against 54.9 cm and 0.269 for fine-tuning 600, at 2.3x the loop time.",
    )
    loop_iterations: int = Field(7000, ge=0, description="Training iterations of each loop (paper: 7000).")
    mask_source: MaskSource = Field(
        MaskSource.VISIBILITY, description="Which pixels of a novel view are kept (see MaskSource)."
    )
    camera_source: CameraSource = Field(
        CameraSource.PLANES_AND_ELLIPSE, description="Where the candidate cameras come from (see CameraSource)."
    )
    colour_consistency: bool = Field(
        True, description="Carry each plane's colours over from the one view that sees it most completely."
    )

    @model_validator(mode="after")
    def _check_ranges(self) -> GenerativeConfig:
        if self.min_invisible > self.max_invisible:
            raise ValueError("min_invisible must not exceed max_invisible")
        if any(not 0.0 < f < 180.0 for f in self.fov_degrees):
            raise ValueError("every fov_degrees must lie in (0, 180)")
        return self

    def fov_for_loop(self, loop: int) -> float:
        """Field of view (degrees) of loop `loop` (0-based); the last value repeats."""
        return self.fov_degrees[min(loop, len(self.fov_degrees) - 1)]
