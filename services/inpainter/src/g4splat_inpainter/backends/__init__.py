"""Inpainting backends, one module each, behind `InpaintBackend`.

`load_backend` builds and loads one; a worker process calls it once per backend it serves.
"""

from __future__ import annotations

from pathlib import Path

from g4splat_shared.enums import InpainterBackend

from g4splat_shared.inpaint_protocol import InpaintImages

from g4splat_inpainter.backends.base import BackendUnavailable, InpaintBackend
from g4splat_inpainter.backends.diffusion import DiffusionBackend
from g4splat_inpainter.backends.mock import MockBackend
from g4splat_inpainter.backends.opencv_telea import OpenCVTeleaBackend


def create_backend(backend: InpainterBackend | str) -> InpaintBackend:
    """An unloaded backend instance."""
    backend = InpainterBackend(backend)
    if backend is InpainterBackend.MOCK:
        return MockBackend()
    if backend is InpainterBackend.OPENCV:
        return OpenCVTeleaBackend()
    return DiffusionBackend(backend)


def load_backend(backend: InpainterBackend | str, weights_dir: Path | None, device: str) -> InpaintBackend:
    """A loaded backend. Raises `BackendUnavailable` when it cannot run here."""
    instance = create_backend(backend)
    instance.load(weights_dir, device)
    return instance


__all__ = [
    "BackendUnavailable",
    "InpaintBackend",
    "InpaintImages",
    "create_backend",
    "load_backend",
]
