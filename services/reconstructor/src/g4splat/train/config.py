"""Settings of the surfel trainer: the 2DGS optimiser and densification, the 2DGS regularisers,
the MAtCha structure loss and G4Splat's extra terms.

Defaults are the papers' values for one G4Splat training round (7000 iterations); where the
released code differs from a paper, the field description gives both. Sources:

- 2DGS: Huang et al., "2D Gaussian Splatting for Geometrically Accurate Radiance Fields",
  SIGGRAPH 2024, and its code (hbb1/2d-gaussian-splatting, `arguments/__init__.py`).
- 3DGS: Kerbl et al., SIGGRAPH 2023 (learning rates, densification, scene extent).
- MAtCha: Guédon et al., CVPR 2025, code Anttwo/MAtCha (structure loss and its schedule,
  depth-order loss, anisotropy loss), reused by G4Splat's released training script.
- G4Splat: Ni et al., ICLR 2026.
"""

from __future__ import annotations

from enum import Enum

from pydantic import BaseModel, ConfigDict, Field, model_validator


class RegularizerWeights(str, Enum):
    """Named (lambda_dist, lambda_normal) pairs for the 2DGS regularisers."""

    G4SPLAT_PAPER = "g4splat_paper"
    G4SPLAT_CODE = "g4splat_code"
    TWO_DGS_BOUNDED = "2dgs_bounded"
    TWO_DGS_UNBOUNDED = "2dgs_unbounded"


REGULARIZER_WEIGHTS: dict[RegularizerWeights, tuple[float, float]] = {
    RegularizerWeights.G4SPLAT_PAPER: (500.0, 0.25),
    # The released G4Splat code switches depth distortion off.
    RegularizerWeights.G4SPLAT_CODE: (0.0, 0.05),
    RegularizerWeights.TWO_DGS_BOUNDED: (1000.0, 0.05),
    RegularizerWeights.TWO_DGS_UNBOUNDED: (100.0, 0.05),
}


class DepthLossKind(str, Enum):
    """How the structure loss compares rendered and supervision depth.

    LOG_L1: |log d_render - log d_sup|, invariant to the scene's unknown scale.
    LOG1P_ABS: log(1 + |d_render - d_sup| / extent), MAtCha's released code (which uses
    log(1 + |d_render - d_sup|) on scenes normalised to unit scale).
    """

    LOG_L1 = "log_l1"
    LOG1P_ABS = "log1p_abs"


class TrainConfig(BaseModel):
    """The surfel training stage."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # ---- budget -------------------------------------------------------------------------
    iterations: int = Field(
        7000, ge=1, description="Optimisation steps per training round (G4Splat: 7000)."
    )
    downscale: float = Field(
        1.0,
        ge=1.0,
        description="Training resolution = input resolution / downscale; the caller resizes "
        "views (render.views.resize_view) before training.",
    )
    max_surfels: int = Field(
        3_000_000,
        ge=1,
        description="Densification stops adding surfels beyond this count (a memory and time "
        "cap; the papers have none).",
    )
    history_interval: int = Field(
        50, ge=1, description="Loss history is recorded every this many iterations."
    )
    snapshot_interval_s: float = Field(
        30.0,
        gt=0.0,
        description="The training stage saves its whole state at most this often (seconds; not "
        "in the papers), so that a worker killed mid-training resumes from there.",
    )
    background: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="Background colour composited behind the surfels (2DGS: black)."
    )

    # ---- appearance model ---------------------------------------------------------------
    sh_degree: int = Field(3, ge=0, le=3, description="Maximum spherical-harmonics degree (3DGS: 3).")
    sh_increase_interval: int = Field(
        1000, ge=1, description="The active SH degree rises by one every this many iterations."
    )
    init_opacity: float = Field(
        0.1, gt=0.0, lt=1.0, description="Opacity of surfels created from points (3DGS/2DGS: 0.1)."
    )
    dense_init_points: int = Field(
        100_000,
        ge=0,
        description="Surfels seeded from the supervision depth maps (chart or plane-aware depth) "
        "besides the sparse points, as MAtCha initialises from its charts; 0 seeds from the sparse "
        "points only (2DGS). Views without supervision depth add none.",
    )
    bare_view_init_points: int = Field(
        10_000,
        ge=0,
        description="Besides those, surfels seeded from the supervision depth (plane, chart or layout "
        "depth) of the views that see fewer than `bare_view_min_points` sparse points, so that a view "
        "structure-from-motion left bare does not start without a surfel (ours, not the paper's: "
        "its monocular depth and dense initialisation cover every view).",
    )
    bare_view_min_points: int = Field(
        30, ge=0, description="Views with fewer sparse points than this get the seeds above."
    )

    # ---- optimiser (3DGS/2DGS learning rates) -------------------------------------------
    position_lr_init: float = Field(
        1.6e-4, gt=0.0, description="Position learning rate at step 0, times the scene extent."
    )
    position_lr_final: float = Field(
        1.6e-6,
        gt=0.0,
        description="Position learning rate at the last step, times the scene extent; the rate "
        "decays log-linearly in between.",
    )
    feature_lr: float = Field(2.5e-3, gt=0.0, description="Learning rate of the SH DC coefficients.")
    sh_rest_lr_divisor: float = Field(
        20.0, gt=0.0, description="Higher-order SH coefficients learn at feature_lr / this (3DGS: 20)."
    )
    opacity_lr: float = Field(0.05, gt=0.0, description="Learning rate of the opacity logits.")
    scaling_lr: float = Field(5e-3, gt=0.0, description="Learning rate of the log-scales.")
    rotation_lr: float = Field(1e-3, gt=0.0, description="Learning rate of the quaternions.")
    adam_eps: float = Field(1e-15, gt=0.0, description="Adam epsilon (3DGS: 1e-15).")
    extent_margin: float = Field(
        1.1,
        gt=0.0,
        description="Scene extent = this x the largest distance of a camera centre from their "
        "mean (3DGS getNerfppNorm).",
    )

    # ---- densification (3DGS/2DGS) ------------------------------------------------------
    densify_from: int = Field(500, ge=0, description="First iteration that densifies.")
    densify_until: int = Field(
        3500,
        ge=0,
        description="Densification stops here: half the schedule (2DGS: 15000 of 30000).",
    )
    densification_interval: int = Field(100, ge=1, description="Densify every this many iterations.")
    densify_grad_threshold: float = Field(
        2e-4,
        gt=0.0,
        description="Clone/split surfels whose mean screen-space positional gradient is at least "
        "this, in the units the 2DGS code uses (pixel gradient x (W, H), "
        "ScreenGradScale.REFERENCE_2DGS).",
    )
    percent_dense: float = Field(
        0.01,
        gt=0.0,
        description="Surfels larger than this x extent are split, smaller ones cloned.",
    )
    split_count: int = Field(2, ge=2, description="A split surfel becomes this many (3DGS: 2).")
    split_scale_divisor: float = Field(
        0.8, gt=0.0, description="Split children get scale / (this x split_count) (3DGS: 0.8)."
    )
    opacity_cull: float = Field(0.05, gt=0.0, lt=1.0, description="Prune surfels less opaque than this.")
    max_screen_radius: float = Field(
        20.0,
        gt=0.0,
        description="After the first opacity reset, prune surfels whose screen radius exceeded "
        "this many pixels since the last densification (2DGS/3DGS: 20).",
    )
    max_world_scale: float = Field(
        0.1,
        gt=0.0,
        description="After the first opacity reset, prune surfels larger than this x extent.",
    )
    opacity_reset_interval: int = Field(
        3000,
        ge=1,
        description="Every this many iterations (while densifying) opacities are reset, but never with fewer "
        "than this many iterations left to recover.",
    )
    opacity_reset_value: float = Field(
        0.01, gt=0.0, lt=1.0, description="Opacity reset clamps opacities to at most this."
    )

    # ---- photometric loss ---------------------------------------------------------------
    lambda_dssim: float = Field(
        0.2, ge=0.0, le=1.0, description="RGB loss = (1 - this) L1 + this (1 - SSIM)."
    )
    ssim_window: int = Field(11, ge=3, description="SSIM Gaussian window size in pixels.")
    ssim_sigma: float = Field(1.5, gt=0.0, description="SSIM Gaussian window sigma in pixels.")

    # ---- 2DGS regularisers --------------------------------------------------------------
    # The released code's weights, not the paper's: on the procedural living room (pm, cpu
    # preset, 5 views, seed 0) they gave Chamfer 51.6 vs 80.7 cm, F-score 13.7 vs 8.7 %, PSNR
    # 12.8 vs 10.4 dB and test-depth AbsRel 0.272 vs 0.309 (normal consistency 0.534 vs 0.549).
    regularizer_weights: RegularizerWeights = Field(
        RegularizerWeights.G4SPLAT_CODE,
        description="Named (lambda_dist, lambda_normal): g4splat_paper (500, 0.25, the G4Splat "
        "paper), g4splat_code (0, 0.05, its released code; the default, which measured better), "
        "2dgs_bounded (1000, 0.05), 2dgs_unbounded (100, 0.05) (the 2DGS paper).",
    )
    lambda_dist: float | None = Field(
        None,
        ge=0.0,
        description="Depth-distortion weight; None takes it from regularizer_weights. It multiplies "
        "the mean squared-depth distortion divided by extent^2 (scale-free; 2DGS uses NDC depth).",
    )
    lambda_normal: float | None = Field(
        None,
        ge=0.0,
        description="Depth-normal consistency weight; None takes it from regularizer_weights.",
    )
    distortion_from: int = Field(
        1500,
        ge=0,
        description="Depth distortion applies after this iteration (G4Splat/MAtCha code: 1500; "
        "2DGS code: 3000 of 30000).",
    )
    normal_consistency_from: int = Field(
        3500,
        ge=0,
        description="Depth-normal consistency applies after this iteration (G4Splat/MAtCha code: "
        "3500; 2DGS paper and code: 7000 of 30000).",
    )

    # ---- MAtCha structure loss (against supervision depth / normals) ---------------------
    structure_enabled: bool = Field(
        True, description="Apply the structure loss on views that carry supervision depth."
    )
    structure_initial_factor: float = Field(
        0.5, ge=0.0, description="Structure weight factor at iteration 0 (MAtCha code: 0.5)."
    )
    structure_decay_interval: int = Field(
        1000, ge=1, description="The factor is divided by structure_decay_base every this many iterations."
    )
    structure_decay_base: float = Field(2.0, ge=1.0, description="Per-interval divisor (MAtCha: 2).")
    structure_min_factor: float = Field(
        0.015, ge=0.0, description="The factor never falls below this (MAtCha: 0.015)."
    )
    depth_loss_kind: DepthLossKind = Field(
        DepthLossKind.LOG_L1,
        description="Depth term: log_l1 |log d - log d_sup| (the brief's scale-invariant form) or "
        "log1p_abs (MAtCha code's log(1 + |d - d_sup|)).",
    )
    structure_depth_weight: float = Field(
        0.375,
        ge=0.0,
        description="Depth term weight x factor (MAtCha code: 0.75 x confidence weighting 0.5).",
    )
    structure_depth_normal_weight: float = Field(
        0.5,
        ge=0.0,
        description="Weight x factor of 1 - cos(normals from rendered depth, supervision normals) "
        "(MAtCha code's 'depth derivative' term: 0.5).",
    )
    structure_normal_weight: float = Field(
        0.5,
        ge=0.0,
        description="Weight x factor of 1 - cos(rendered normals, supervision normals) (MAtCha: 0.5).",
    )
    structure_curvature_weight: float = Field(
        0.25,
        ge=0.0,
        description="Weight x factor of |curvature(rendered normals) - curvature(supervision "
        "normals)| (MAtCha: 0.25).",
    )

    # ---- depth order (MAtCha) -----------------------------------------------------------
    depth_order_schedule: tuple[tuple[int, float], ...] = Field(
        ((1500, 1.0), (3000, 0.1), (4500, 0.01), (6000, 0.001)),
        description="(after iteration, weight) steps of the depth-order loss; 0 before the first "
        "(G4Splat/MAtCha code for a 7000-iteration round).",
    )
    depth_order_max_shift_ratio: float = Field(
        0.05,
        gt=0.0,
        le=1.0,
        description="Pixel pairs are at most this x max(H, W) apart (MAtCha: 0.05).",
    )
    depth_order_log_scale: float = Field(
        20.0, gt=0.0, description="Penalty is log(1 + this x violation / extent) (MAtCha: 20)."
    )

    # ---- anisotropy (MAtCha / G4Splat code) ---------------------------------------------
    lambda_anisotropy: float = Field(
        0.1, ge=0.0, description="Weight of the anisotropy penalty (G4Splat code: 0.1)."
    )
    anisotropy_max_ratio: float = Field(
        5.0, ge=1.0, description="Max/min scale ratio above which surfels are penalised (5)."
    )

    @model_validator(mode="after")
    def _check_schedule(self) -> TrainConfig:
        if self.densify_until < self.densify_from:
            raise ValueError("densify_until must not precede densify_from")
        steps = [step for step, _ in self.depth_order_schedule]
        if steps != sorted(steps):
            raise ValueError("depth_order_schedule must be sorted by iteration")
        return self

    def dist_weight(self) -> float:
        """lambda_dist in effect: the explicit field, else the named set's."""
        if self.lambda_dist is not None:
            return self.lambda_dist
        return REGULARIZER_WEIGHTS[self.regularizer_weights][0]

    def normal_weight(self) -> float:
        """lambda_normal in effect: the explicit field, else the named set's."""
        if self.lambda_normal is not None:
            return self.lambda_normal
        return REGULARIZER_WEIGHTS[self.regularizer_weights][1]
