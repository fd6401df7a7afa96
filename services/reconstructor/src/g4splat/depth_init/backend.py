"""The depth backend interface: an estimate per view, depth or disparity, with a confidence."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np
from g4splat_shared.camera import Camera


class DepthKind(str, Enum):
    """What `DepthEstimate.values` holds.

    DEPTH: camera z-depth (scene units when the backend is metric, as MVS is with known poses).
    DISPARITY: an affine function of inverse depth with unknown scale and shift (relative
    monocular networks such as Depth Anything V2); larger is nearer.
    """

    DEPTH = "depth"
    DISPARITY = "disparity"


@dataclass(frozen=True)
class DepthEstimate:
    """One view's estimate.

    Attributes:
        values: [H, W] float32 depth or disparity (see `kind`); NaN where there is none.
        kind: what `values` holds.
        confidence: [H, W] float32 in [0, 1]; 0 exactly where `values` is NaN.
    """

    values: np.ndarray
    kind: DepthKind
    confidence: np.ndarray

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.float32)
        confidence = np.asarray(self.confidence, dtype=np.float32)
        if values.ndim != 2:
            raise ValueError(f"values must be [H, W], got {values.shape}")
        if confidence.shape != values.shape:
            raise ValueError(f"confidence must be {values.shape}, got {confidence.shape}")
        confidence = np.where(np.isfinite(values), np.clip(np.nan_to_num(confidence), 0.0, 1.0), 0.0)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "kind", DepthKind(self.kind))
        object.__setattr__(self, "confidence", confidence.astype(np.float32))

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape  # type: ignore[return-value]

    @property
    def valid(self) -> np.ndarray:
        """[H, W] bool: finite values with positive confidence."""
        return np.isfinite(self.values) & (self.confidence > 0)

    def disparity(self) -> np.ndarray:
        """[H, W] values in disparity space: 1 / depth for DEPTH (NaN where depth <= 0), else as is."""
        if self.kind is DepthKind.DISPARITY:
            return self.values
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.values > 0, 1.0 / self.values, np.nan).astype(np.float32)


@dataclass(frozen=True)
class DepthView:
    """What a backend gets for one view.

    Attributes:
        image: [H, W, 3] uint8 RGB.
        camera: pinhole camera of `image` (same size).
        depth_range: (near, far) z-depth bounds from the sparse points, or None when unknown.
    """

    image: np.ndarray
    camera: Camera
    depth_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        h, w = self.camera.height, self.camera.width
        if self.image.shape != (h, w, 3):
            raise ValueError(f"view {self.camera.name!r}: image must be [{h}, {w}, 3], got {self.image.shape}")


Progress = Callable[[float, str], None]
"""Receives (fraction done in [0, 1], message); may raise to stop (e.g. on cancellation)."""


def no_progress(fraction: float, message: str = "") -> None:
    pass


class DepthBackend(Protocol):
    """Estimates depth for a set of views of one scene.

    Monocular backends treat each view on its own; multi-view ones use the others as sources.
    """

    name: str

    def estimate_views(self, views: Sequence[DepthView], progress: Progress = no_progress) -> list[DepthEstimate]:
        """One estimate per view, each of its view's image size, in order."""
        ...
