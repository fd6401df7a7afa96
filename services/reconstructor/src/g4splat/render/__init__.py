"""2DGS surfel rasterizer: `rasterize_surfels` on the `cpu`, `torch` or `gsplat` backend, and
what every stage that renders shares: the surfel model (`surfel_model`) and its checkpoints
(`checkpoint`), the training view (`views`), renders as arrays (`surfels`) and the backend
fallback (`backend_choice`).

Importing this package is light (no torch): the torch-backed names load on first access, so
that `g4splat.config` can compose `RasterConfig` without pulling torch into the API service.
The maths every backend shares is in `semantics.md`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from g4splat.render.raster_config import RasterBackend, RasterConfig

if TYPE_CHECKING:
    from g4splat.render.api import rasterize_surfels
    from g4splat.render.cpu_backend import CpuBackendUnavailable, has_cpu_backend
    from g4splat.render.gsplat_backend import has_gsplat
    from g4splat.render.output import RasterOutput, ScreenGradScale

_LAZY = {
    "rasterize_surfels": "g4splat.render.api",
    "RasterOutput": "g4splat.render.output",
    "ScreenGradScale": "g4splat.render.output",
    "has_cpu_backend": "g4splat.render.cpu_backend",
    "CpuBackendUnavailable": "g4splat.render.cpu_backend",
    "has_gsplat": "g4splat.render.gsplat_backend",
}

__all__ = ["RasterBackend", "RasterConfig", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'g4splat.render' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
