"""The backend interface: load once per process, then complete targets request by request."""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest


class BackendUnavailable(Exception):
    """The backend cannot run here (missing weights, missing library); the message says why."""

    code = "backend_unavailable"


class InpaintBackend(Protocol):
    """A model that completes the unseen pixels of target views.

    `load` runs once per worker process (it may take minutes for a diffusion model);
    `inpaint` must return one [H, W, 3] uint8 image per target, of the target's size, and should
    leave seen pixels as they were.
    """

    name: InpainterBackend

    def load(self, weights_dir: Path | None, device: str) -> None: ...

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]: ...
