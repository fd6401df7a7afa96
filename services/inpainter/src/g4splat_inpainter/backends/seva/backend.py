"""The Stable Virtual Camera backend: generates each target view from the reference photos and
the cameras alone.

SEVA takes no renders and no masks: it generates whole target views, and the generative loop's
colour consistency composites them with the render's seen pixels, as for any backend.
Weights: ``<weights_dir>/seva/`` in the layout `weights.py` describes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest

from g4splat_inpainter.backends.base import BackendUnavailable, checked_weights_folder
from g4splat_inpainter.backends.seva.config import SevaSampling
from g4splat_inpainter.runtime import RuntimeOptions


class Backend:
    """SEVA behind the inpaint protocol; `load` once, then `inpaint` per request."""

    name = InpainterBackend.SEVA

    def __init__(self, sampling: SevaSampling | None = None) -> None:
        self._models = None
        self._runtime = RuntimeOptions()
        self.sampling = sampling or SevaSampling()

    @classmethod
    def from_random(cls, size: str, runtime: RuntimeOptions, seed: int = 0) -> Backend:
        """A loaded backend with random weights: "tiny" (tests, CPU) or "full" (the published
        shapes, for timing on a GPU)."""
        from g4splat_inpainter.backends.seva.weights import random_models

        backend = cls()
        backend._attach(random_models(size, seed), runtime)
        return backend

    def load(self, weights_dir: Path | None, runtime: RuntimeOptions) -> None:
        """Load `<weights_dir>/seva/` onto `runtime.device`.

        Raises:
            BackendUnavailable: no folder, a folder that fails `check_weights` (the message lists
                every problem), or torch / diffusers / transformers missing.
        """
        from g4splat_inpainter.backends.seva.weights import check_weights, load_models

        folder = checked_weights_folder(self.name, weights_dir, check_weights)
        self._attach(load_models(folder), runtime)

    def _attach(self, models: tuple, runtime: RuntimeOptions) -> None:
        from g4splat_inpainter.backends.seva.pipeline import SevaModels

        self._runtime = runtime
        self._models = SevaModels(*models, runtime=runtime)

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]:
        """One generated image per target, at the target's size.

        Raises:
            BackendUnavailable: called before `load`.
            ValueError: a request without reference views (SEVA needs at least one photo).
        """
        if self._models is None:
            raise BackendUnavailable("inpainter 'seva' was never loaded")
        if not request.references:
            raise ValueError("the seva inpainter needs at least one reference view (a photo with its camera)")
        from g4splat_inpainter.backends.seva.generate import generate_views

        refs = [v.camera.to_camera() for v in request.references]
        targets = [v.camera.to_camera() for v in request.targets]
        return generate_views(
            self._models,
            self.sampling,
            list(images.references),
            refs,
            targets,
            steps=request.parameters.num_inference_steps or self.sampling.steps,
            generator=self._runtime.generator(request.seed),
            guidance=request.parameters.guidance_scale,
        )
