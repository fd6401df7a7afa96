"""The current surfels rendered from one camera, and the array conversions the loop keeps."""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera
from PIL import Image

from g4splat.job.context import JobContext
from g4splat.render.backend_choice import resolve_raster
from g4splat.render.surfel_model import SurfelModel
from g4splat.render.surfels import SurfelRender, render_surfels


def render_view(ctx: JobContext, model: SurfelModel, camera: Camera) -> SurfelRender:
    """`model` rendered from `camera` with the job's rasterizer (its choice notes go to the job)."""
    raster, notes = resolve_raster(ctx.config.raster)
    for text in notes:
        ctx.note(text)
    return render_surfels(
        model,
        camera,
        backend=raster.backend.value,
        raster=raster,
        background=ctx.config.train.background,
        device=ctx.config.device,
    )


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    """[H, W, 3] float colours in [0, 1] as [H, W, 3] uint8, rounded."""
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def nan_where_empty(depth: np.ndarray) -> np.ndarray:
    """[H, W] depth as float32 with NaN where it is not finite and positive (nothing hit)."""
    return np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(np.float32)


def resized(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """[H, W, 3] uint8 `image` at [height, width] (bilinear); itself when already that size."""
    if image.shape[:2] == (height, width):
        return image
    return np.asarray(Image.fromarray(image).resize((width, height), Image.BILINEAR))
