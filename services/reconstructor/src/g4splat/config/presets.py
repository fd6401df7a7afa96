"""The registry of presets: per section, the fields a preset changes from the paper defaults."""

from __future__ import annotations

from typing import Any

from g4splat_shared.enums import Preset

from g4splat.config.pipeline import PipelineConfig

# Surfel training budgets. cpu: a 5-view 640x480 scene at half resolution in minutes on two
# cores; every iteration-valued setting is the paper's scaled by 2000 / 7000.
_TRAIN_CPU: dict[str, Any] = {
    "iterations": 2000,
    "downscale": 2.0,
    # Per-iteration cost grows about 1.3x from 30k to 100k surfels at 320x240; the cap keeps
    # a densified model within the budget.
    "max_surfels": 150_000,
    # Seeding 30k surfels from the plane-aware depth of the living room (pm, 5 views, seed 1;
    # planes' normal smoothing on) gave F-score 13.9 vs 9.0 % but Chamfer 83 vs 75 cm and 3x
    # the training time: the weight-free charts are wrong where they were interpolated, and
    # the surfels start there.
    "dense_init_points": 0,
    # Views the sparse points miss (the office: three of five) still start with surfels.
    "bare_view_init_points": 5_000,
    "sh_increase_interval": 300,
    "densify_from": 150,
    "densify_until": 1000,
    # 3000 / 7000 x 2000 = 857, rounded to a densification step as the paper's 3000 is, so
    # the reset surfels get a full interval to recover before the next pruning.
    "opacity_reset_interval": 800,
    "distortion_from": 430,
    "normal_consistency_from": 1000,
    "structure_decay_interval": 290,
    "depth_order_schedule": ((430, 1.0), (860, 0.1), (1290, 0.01), (1710, 0.001)),
}
# test: tens of iterations on tiny images, seconds.
_TRAIN_TEST: dict[str, Any] = {
    "iterations": 30,
    "downscale": 8.0,
    "max_surfels": 20_000,
    "dense_init_points": 2_000,
    "bare_view_init_points": 200,
    "history_interval": 5,
    # Test jobs train for seconds; the compose soak kills their workers every few seconds.
    "snapshot_interval_s": 2.0,
    "sh_increase_interval": 10,
    "densify_from": 5,
    "densify_until": 15,
    "densification_interval": 5,
    "opacity_reset_interval": 10,
    "distortion_from": 5,
    "normal_consistency_from": 15,
    "structure_decay_interval": 5,
    "depth_order_schedule": ((5, 1.0), (10, 0.1), (15, 0.01), (20, 0.001)),
}

# Mesh extraction: cpu fuses at about 1.4 cm voxels in a room (5 m depth range / 384; 512 gave
# 1.3 M triangles, a 120 MB OBJ, for the same 5 cm F-score); test fuses the expected depth at
# any opacity, since tens of iterations never make surfels opaque enough for a median depth.
_MESH_CPU: dict[str, Any] = {"resolution": 384}
_MESH_TEST: dict[str, Any] = {"resolution": 128, "depth": "expected", "min_alpha": 0.01, "preview_width": 160}
_POSES_TEST: dict[str, Any] = {"min_points": 20, "triangulation": {"max_num_features": 2048}}

# Ingest: cpu keeps photos at most 960 px on the longer side (half of 1080p) and 24 video
# keyframes; test works on 320 px images and 8 keyframes.
_INGEST_CPU: dict[str, Any] = {"max_image_size": 960, "video": {"target_frames": 24}}
_INGEST_TEST: dict[str, Any] = {"max_image_size": 320, "video": {"target_frames": 8}}

# Planes: test works on 160 px images and fits fewer RANSAC hypotheses on fewer points; the
# masks' sizes scale with the image and need no change.
_PLANES_TEST: dict[str, Any] = {
    "resolution": 160,
    "fit": {"trials": 200, "max_points": 5000},
    "merge": {"points_per_view": 5000},
}

# Geometry front-end budgets. cpu: stereo at 320 px with 64 planes, charts at 128 px for 300
# iterations (MAtCha: 512 px, 1000 iterations); test: seconds on tiny images.
_DEPTH_INIT_CPU: dict[str, Any] = {"mvs": {"num_planes": 64}}
_DEPTH_INIT_TEST: dict[str, Any] = {"mvs": {"resolution": 96, "num_planes": 32}}
_CHARTS_CPU: dict[str, Any] = {"resolution": 128, "iterations": 300}
_CHARTS_TEST: dict[str, Any] = {"resolution": 32, "iterations": 10, "history_interval": 5}

# Generative loop. cpu: a 96-voxel grid and four 256 px views per loop, 600 iterations of
# training per loop (minutes on two cores; the paper: 256 voxels, ten 512 px views, 7000).
# test: three loops of two 64 px views, two denoising steps of a diffusion inpainter and ten
# iterations; tens of training iterations leave the surfels translucent (alpha about 0.01 to
# 0.05), so a pixel counts as seen from the mesh test preset's alpha 0.01 and any unseen share
# qualifies a view.
_GENERATIVE_CPU: dict[str, Any] = {
    "grid_resolution": 96,
    "width": 256,
    "height": 256,
    "views_per_loop": 4,
    # Fine-tuning 600 iterations a loop keeps `make demo` within its time budget; retraining the
    # whole schedule measured better (see GenerativeConfig.loop_training): `--set
    # generative.loop_training=retrain --set generative.loop_iterations=2000`.
    "loop_training": "finetune",
    "loop_iterations": 600,
}
_GENERATIVE_TEST: dict[str, Any] = {
    "loops": 3,
    "grid_resolution": 24,
    "width": 64,
    "height": 64,
    "views_per_loop": 2,
    "inpaint_steps": 2,
    "loop_iterations": 10,
    "ellipse_views": 8,
    "max_planes": 3,
    "position_candidates": 256,
    "alpha_threshold": 0.01,
    "min_invisible": 0.0,
    "max_invisible": 1.0,
    "max_covisibility": 1.0,
}

# Single photo: test generates six views in two denoising steps (tiny random models, seconds).
_SINGLE_VIEW_TEST: dict[str, Any] = {"views": 6, "steps": 2}

PRESETS: dict[Preset, dict[str, Any]] = {
    # The paper preset is the GPU budget: gsplat rasterizes there (cpu/test keep the native CPU one).
    Preset.PAPER: {"raster": {"backend": "gsplat"}},
    Preset.CPU: {"depth_init": _DEPTH_INIT_CPU, "charts": _CHARTS_CPU, "train": _TRAIN_CPU, "mesh": _MESH_CPU, "ingest": _INGEST_CPU, "generative": _GENERATIVE_CPU},
    Preset.TEST: {"depth_init": _DEPTH_INIT_TEST, "charts": _CHARTS_TEST, "eval": {"samples": 20_000, "normal_samples": 20_000}, "train": _TRAIN_TEST, "mesh": _MESH_TEST, "poses": _POSES_TEST, "ingest": _INGEST_TEST, "planes": _PLANES_TEST, "generative": _GENERATIVE_TEST, "single_view": _SINGLE_VIEW_TEST},
}


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict):
            out[key] = _merge(out[key] if isinstance(out.get(key), dict) else {}, value)
        else:
            out[key] = value
    return out


def merge_overrides(*layers: dict[str, Any] | None) -> dict[str, Any]:
    """Nested {section: {field: value}} layers merged in order, later ones winning per field."""
    out: dict[str, Any] = {}
    for layer in layers:
        out = _merge(out, layer or {})
    return out


def resolve_config(preset: Preset | str, overrides: dict[str, Any] | None = None) -> PipelineConfig:
    """The paper defaults, then the preset's changes, then the caller's `overrides`.

    Args:
        preset: a `Preset` or its value.
        overrides: nested {section: {field: value}} applied last.
    Raises:
        ValueError: unknown preset; pydantic.ValidationError: unknown or invalid field.
    """
    preset = Preset(preset)
    data = _merge(PRESETS[preset], overrides or {})
    return PipelineConfig.model_validate(data)
