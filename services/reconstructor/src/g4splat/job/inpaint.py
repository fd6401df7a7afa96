"""What a stage asks of an inpainter, and what it gets back.

The job context carries an `Inpainter` (`JobContext.inpaint_client`); the adapters above the
stages build one (`g4splat.inpaint.client.InpaintClient`: in this process, or through the
inpaint queues) and pass it in, so that a stage never knows which transport answers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintParameters, InpaintTimings


class InpaintTimeout(Exception):
    """No inpaint worker answered in time (none running for the backend, or all busy)."""

    code = "inpaint_timeout"


class InpaintFailed(Exception):
    """The inpainter answered with an error (e.g. a backend without its weights)."""

    def __init__(self, message: str, code: str = "inpaint_failed") -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class InpaintView:
    """A reference photo: image [H, W, 3] uint8 and its camera."""

    image: np.ndarray
    camera: Camera


@dataclass(frozen=True)
class InpaintTarget:
    """A render to complete: image [H, W, 3] uint8, seen [H, W] bool (True = keep), camera."""

    image: np.ndarray
    seen: np.ndarray
    camera: Camera


@dataclass(frozen=True)
class InpaintOutput:
    """The completed targets, [H, W, 3] uint8 each, in the order they were given."""

    request_id: str
    images: tuple[np.ndarray, ...]
    timings: InpaintTimings


class Inpainter(Protocol):
    """Completes the unseen pixels of renders (see `g4splat.inpaint.client.InpaintClient`)."""

    def inpaint(
        self,
        backend: InpainterBackend,
        seed: int,
        targets: Sequence[InpaintTarget],
        references: Sequence[InpaintView] = (),
        parameters: InpaintParameters | None = None,
    ) -> InpaintOutput: ...
