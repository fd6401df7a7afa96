"""The diffusion backends of the paper (See3D, ViewCrafter, SEVA): refused without their weights.

Their weights cannot be fetched by this service; an operator places them under
``<weights_dir>/<backend>/``. Until a runner for a backend ships, asking for it fails at load
time, naming the folder, rather than silently falling back to another model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest

from g4splat_inpainter.backends.base import BackendUnavailable

SOURCES = {
    InpainterBackend.SEE3D: "See3D (Ma et al., CVPR 2025), the model G4Splat uses",
    InpainterBackend.VIEWCRAFTER: "ViewCrafter (Yu et al., 2024)",
    InpainterBackend.SEVA: "Stable Virtual Camera (Zhou et al., 2025)",
}


def weights_folder(weights_dir: Path | None, backend: InpainterBackend) -> Path | None:
    return None if weights_dir is None else Path(weights_dir) / backend.value


class DiffusionBackend:
    """A backend whose model is not available in this deployment."""

    def __init__(self, name: InpainterBackend) -> None:
        self.name = name

    def load(self, weights_dir: Path | None, device: str) -> None:
        folder = weights_folder(weights_dir, self.name)
        source = SOURCES[self.name]
        if folder is None:
            raise BackendUnavailable(
                f"inpainter {self.name.value!r} needs the {source} weights but no weights folder "
                "is configured (set G4SPLAT_WEIGHTS_DIR); use --inpainter opencv instead"
            )
        if not folder.is_dir():
            raise BackendUnavailable(
                f"inpainter {self.name.value!r} needs the {source} weights in {folder}, which does "
                "not exist; use --inpainter opencv instead"
            )
        raise BackendUnavailable(
            f"weights found in {folder}, but this release has no runner for {self.name.value!r}; "
            "use --inpainter opencv instead"
        )

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]:
        raise BackendUnavailable(f"inpainter {self.name.value!r} was never loaded")
