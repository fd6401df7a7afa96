"""A deterministic stand-in for tests: unseen pixels get a seeded pattern, seen ones stay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest

from g4splat_inpainter.runtime import RuntimeOptions


def mock_fill(seed: int, index: int, height: int, width: int) -> np.ndarray:
    """The pattern the mock paints into target `index` of a request with `seed`.

    A base colour drawn from ``default_rng([seed, index])`` plus a diagonal ramp, so that
    different requests and targets are told apart and a test can recompute the answer.

    Returns:
        [height, width, 3] uint8.
    """
    base = np.random.default_rng([seed, index]).integers(0, 256, size=3)
    v, u = np.mgrid[0:height, 0:width]
    ramp = (3 * u + 5 * v) % 32
    return ((base[None, None, :] + ramp[..., None]) % 256).astype(np.uint8)


class MockBackend:
    name = InpainterBackend.MOCK

    def load(self, weights_dir: Path | None, runtime: RuntimeOptions) -> None:
        """Nothing to load."""

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]:
        completed = []
        for index, (render, seen) in enumerate(zip(images.targets, images.seen)):
            fill = mock_fill(request.seed, index, *seen.shape)
            completed.append(np.where(seen[..., None], render, fill))
        return completed
