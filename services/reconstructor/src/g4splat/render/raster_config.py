"""Settings of the 2DGS rasterizer (light: no torch), shared by every backend.

The numbers are those of the 2DGS paper and its released rasterizer
(hbb1/diff-surfel-rasterization); `semantics.md` beside this file says how each is used.
"""

from __future__ import annotations

import math
from enum import Enum

from pydantic import BaseModel, ConfigDict, Field


class RasterBackend(str, Enum):
    """Which implementation composites the surfels (all share `semantics.md`)."""

    CPU = "cpu"
    TORCH = "torch"
    GSPLAT = "gsplat"


class RasterConfig(BaseModel):
    """The `raster` section of the pipeline config."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    backend: RasterBackend = Field(
        RasterBackend.CPU,
        description="Compositor: 'cpu' (native C++ extension), 'torch' (pure-PyTorch reference) "
        "or 'gsplat' (CUDA, gsplat.rasterization_2dgs; the paper preset picks it).",
    )
    tile_size: int = Field(16, ge=4, le=64, description="Tile edge in pixels for binning (2DGS: 16).")
    alpha_min: float = Field(
        1.0 / 255.0, gt=0.0, lt=1.0, description="Pairs with alpha below this are skipped (2DGS: 1/255)."
    )
    alpha_max: float = Field(
        0.99,
        gt=0.0,
        lt=1.0,
        description="alpha = min(alpha_max, opacity * G) (2DGS: 0.99; gsplat hard-codes 0.999).",
    )
    transmittance_min: float = Field(
        1e-4,
        gt=0.0,
        lt=1.0,
        description="A pixel stops before the surfel that would take its transmittance below this "
        "(3DGS/2DGS: 1e-4).",
    )
    median_transmittance: float = Field(
        0.5,
        gt=0.0,
        lt=1.0,
        description="Median depth: depth of the surfel at which transmittance first drops to or "
        "below this value (2DGS: 0.5).",
    )
    lowpass_radius_px: float = Field(
        math.sqrt(2.0) / 2.0,
        gt=0.0,
        description="Standard deviation in pixels of the screen-space low-pass Gaussian around the "
        "projected centre (2DGS: sqrt(2)/2, i.e. FilterInvSquare = 2).",
    )
    depth_eps: float = Field(
        1e-6, gt=0.0, description="depth_expected = sum(w z) / max(alpha, depth_eps)."
    )
    num_threads: int = Field(
        0, ge=0, description="Threads of the cpu backend; 0 uses torch.get_num_threads()."
    )
