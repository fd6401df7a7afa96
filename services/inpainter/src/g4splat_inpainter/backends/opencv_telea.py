"""The weight-free default: OpenCV's fast-marching inpainting (Telea 2004)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest

from g4splat_inpainter.backends.base import BackendUnavailable
from g4splat_inpainter.runtime import RuntimeOptions


class OpenCVTeleaBackend:
    """Propagates colours from the seen border into each hole; no notion of the scene."""

    name = InpainterBackend.OPENCV

    def __init__(self) -> None:
        self._cv2: ModuleType | None = None

    def load(self, weights_dir: Path | None, runtime: RuntimeOptions) -> None:
        try:
            import cv2
        except ImportError as exc:
            raise BackendUnavailable(
                "the opencv inpainter needs OpenCV: pip install opencv-python-headless"
            ) from exc
        self._cv2 = cv2

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]:
        if self._cv2 is None:
            raise RuntimeError("OpenCVTeleaBackend.inpaint called before load")
        radius = float(request.parameters.opencv_radius_px)
        completed = []
        for render, seen in zip(images.targets, images.seen):
            if seen.all():
                completed.append(render.copy())
                continue
            holes = np.where(seen, 0, 255).astype(np.uint8)
            filled = self._cv2.inpaint(np.ascontiguousarray(render), holes, radius, self._cv2.INPAINT_TELEA)
            completed.append(np.where(seen[..., None], render, filled))
        return completed
