"""Which rasterizer backend a job's renders use: the configured one, or its fallback here."""

from __future__ import annotations

from g4splat.render.cpu_backend import has_cpu_backend
from g4splat.render.raster_config import RasterBackend, RasterConfig


def resolve_raster(raster: RasterConfig) -> tuple[RasterConfig, list[str]]:
    """`raster`, with the 'cpu' backend swapped for 'torch' when the native build is unavailable.

    Returns the settings to use and the notes to record (empty when nothing changed).
    """
    if raster.backend is RasterBackend.CPU and not has_cpu_backend():
        note = "native cpu rasterizer unavailable (see g4splat.render.cpu_backend); trained with the torch backend"
        return raster.model_copy(update={"backend": RasterBackend.TORCH}), [note]
    return raster, []
