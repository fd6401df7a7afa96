"""Inpainting backends behind `InpaintBackend`: two weight-free ones here, and one package per
diffusion model (`backends/<name>/backend.py` with class `Backend`, `backends/<name>/weights.py`
with `check_weights` and `write_tiny_weights`).

The diffusion packages are imported only when asked for, so listing or checking backends loads
no torch, and an installation without one says so clearly. `load_backend` builds and loads a
backend; a worker process calls it once per backend it serves.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages

from g4splat_inpainter.backends.base import BackendUnavailable, InpaintBackend, checked_weights_folder
from g4splat_inpainter.runtime import RuntimeOptions

DIFFUSION_PACKAGES: dict[InpainterBackend, str] = {
    InpainterBackend.SEE3D: "g4splat_inpainter.backends.see3d",
    InpainterBackend.SEVA: "g4splat_inpainter.backends.seva",
    InpainterBackend.VIEWCRAFTER: "g4splat_inpainter.backends.viewcrafter",
    InpainterBackend.DIFFUSERS: "g4splat_inpainter.backends.diffusers",
}


def diffusion_module(backend: InpainterBackend | str, part: str) -> ModuleType:
    """Module `part` ('backend' or 'weights') of a diffusion backend's package.

    Raises:
        BackendUnavailable: the backend has no package in this installation, or a library it
            needs is not installed (the message names it).
        ValueError: `backend` has no weights (mock, opencv).
    """
    backend = InpainterBackend(backend)
    if backend not in DIFFUSION_PACKAGES:
        raise ValueError(f"inpainter {backend.value!r} has no weights")
    package = DIFFUSION_PACKAGES[backend]
    name = f"{package}.{part}"
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        missing = exc.name or ""
        if missing == "g4splat_inpainter.backends" or missing.startswith(package):
            raise BackendUnavailable(
                f"inpainter {backend.value!r} is not part of this installation ({name} is missing)"
            ) from exc
        raise BackendUnavailable(
            f"inpainter {backend.value!r} needs the Python package {missing.split('.')[0]!r}: "
            "pip install 'g4splat-inpainter[models]'"
        ) from exc


def create_backend(backend: InpainterBackend | str) -> InpaintBackend:
    """An unloaded backend instance."""
    backend = InpainterBackend(backend)
    if backend is InpainterBackend.MOCK:
        from g4splat_inpainter.backends.mock import MockBackend

        return MockBackend()
    if backend is InpainterBackend.OPENCV:
        from g4splat_inpainter.backends.opencv_telea import OpenCVTeleaBackend

        return OpenCVTeleaBackend()
    return diffusion_module(backend, "backend").Backend()


def load_backend(
    backend: InpainterBackend | str, weights_dir: Path | None, runtime: RuntimeOptions | None = None
) -> InpaintBackend:
    """A loaded backend. Raises `BackendUnavailable` when it cannot run here."""
    instance = create_backend(backend)
    instance.load(weights_dir, runtime or RuntimeOptions())
    return instance


__all__ = [
    "DIFFUSION_PACKAGES",
    "BackendUnavailable",
    "InpaintBackend",
    "InpaintImages",
    "RuntimeOptions",
    "checked_weights_folder",
    "create_backend",
    "diffusion_module",
    "load_backend",
]
