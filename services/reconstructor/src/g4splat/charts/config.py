"""`config.charts`: MAtCha chart alignment (Guédon et al., "MAtCha Gaussians", CVPR 2025).

Defaults follow the released code (Anttwo/MAtCha, `align_charts_in_parallel` and
`ParallelAligner`), which G4Splat runs unchanged; fields say where the paper's text differs.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class ChartsConfig(BaseModel):
    """The charts stage: deform each view's initial depth into charts that agree with the
    sparse points and with each other while keeping their shape."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # ---- resolution and scale -----------------------------------------------------------
    resolution: int = Field(
        512,
        ge=8,
        description="Charts have their longer side at this many pixels (MAtCha: 512, the "
        "resolution of its depth priors).",
    )
    target_scale: float = Field(
        5.0,
        gt=0.0,
        description="The optimisation runs in a frame scaled so that the cameras' spatial extent is "
        "this (MAtCha: target_scale=5), which makes its learning rates and thresholds "
        "independent of the scene's units.",
    )
    extent_margin: float = Field(
        1.1,
        gt=0.0,
        description="Camera spatial extent = this x the largest distance of a camera centre from "
        "their mean (3DGS getNerfppNorm, which MAtCha's cameras wrapper uses).",
    )
    min_extent_depth_ratio: float = Field(
        0.1,
        gt=0.0,
        description="The extent is at least this x the median initial depth, so that views taken "
        "from nearly one spot do not blow the scale up (ours; MAtCha assumes spread cameras).",
    )

    # ---- deformation model --------------------------------------------------------------
    grid_resolutions: tuple[float, ...] = Field(
        (0.05, 0.1, 0.2, 0.4),
        description="Feature grids per chart, each this fraction of the chart's size (MAtCha "
        "code: multi-resolution encoding; the paper describes one grid at r = 0.4).",
    )
    features_per_grid: int = Field(8, ge=1, description="Features per grid cell (MAtCha: 8; 4 x 8 = 32 in all).")
    depth_bins: int = Field(
        30,
        ge=2,
        description="Learnable depth encoding: bins at the quantiles of each chart's initial depth, "
        "linearly interpolated (MAtCha: 30), added to the grid features.",
    )
    mlp_layers: int = Field(3, ge=1, description="Hidden layers of the shared deformation MLP (MAtCha: 3).")
    mlp_width: int = Field(64, ge=1, description="Width of those layers (MAtCha: 64).")
    init_range: float = Field(
        1e-4, gt=0.0, description="Grid and depth features start uniform in [-this, this] (MAtCha: 1e-4)."
    )
    deformation_radius_factor: float = Field(
        1.0,
        gt=0.0,
        description="The MLP's output is scaled by this x the camera extent: a displacement along "
        "the pixel's ray (MAtCha: deformation_radius_factor=1).",
    )

    # ---- losses -------------------------------------------------------------------------
    confidence_weighting: float = Field(
        0.2,
        gt=0.0,
        description="Fit loss per point: C |d - z| - this x log C, C = 1 + exp(c) the learnable "
        "confidence (MAtCha: 0.2).",
    )
    normal_weight: float = Field(
        4.0, ge=0.0, description="Structure loss, normal term 1 - n . n0 (MAtCha: normal_loss_weight=4)."
    )
    curvature_weight: float = Field(
        1.0,
        ge=0.0,
        description="Structure loss, curvature term |k - k0| (MAtCha: curvature_loss_weight=1).",
    )
    alignment_weight: float = Field(
        5.0, ge=0.0, description="Mutual alignment of overlapping charts (MAtCha: matching_loss_weight=5)."
    )
    attraction_threshold: float = Field(
        0.05,
        gt=0.0,
        description="Pixels of one chart attract another chart where their initial depths are within "
        "this x camera extent (MAtCha: matching_thr_factor=1/20).",
    )

    # ---- optimisation -------------------------------------------------------------------
    iterations: int = Field(1000, ge=1, description="Adam steps (MAtCha: n_iterations=1000).")
    encodings_lr: float = Field(
        1e-2, gt=0.0, description="Learning rate of the grids and depth encodings (MAtCha: 1e-2)."
    )
    mlp_lr: float = Field(1e-3, gt=0.0, description="Learning rate of the MLP (MAtCha: 1e-3).")
    confidence_lr: float = Field(1e-3, gt=0.0, description="Learning rate of the confidence logits (MAtCha: 1e-3).")
    history_interval: int = Field(50, ge=1, description="Losses are recorded every this many iterations.")

    # ---- outputs ------------------------------------------------------------------------
    visibility_tolerance: float = Field(
        0.1,
        gt=0.0,
        description="A chart pixel counts as seen by another view when its depth there is within "
        "this relative difference of that view's chart depth (G4Splat: 10%).",
    )

    @model_validator(mode="after")
    def _check(self) -> ChartsConfig:
        if not self.grid_resolutions or any(not 0.0 < r <= 1.0 for r in self.grid_resolutions):
            raise ValueError(f"charts.grid_resolutions must be in (0, 1], got {self.grid_resolutions}")
        return self
