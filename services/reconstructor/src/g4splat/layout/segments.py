"""Line segments of an image: OpenCV's LSD (von Gioi et al., PAMI 2010)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Segments:
    """Line segments of one image.

    Attributes:
        endpoints: [N, 2, 2] float64 pixel (x, y) of both ends, OpenCV pixel centres.
    """

    endpoints: np.ndarray

    def __post_init__(self) -> None:
        e = np.asarray(self.endpoints, dtype=np.float64).reshape(-1, 2, 2)
        object.__setattr__(self, "endpoints", e)

    def __len__(self) -> int:
        return len(self.endpoints)

    @property
    def lengths(self) -> np.ndarray:
        """[N] length in pixels."""
        return np.linalg.norm(self.endpoints[:, 1] - self.endpoints[:, 0], axis=-1)

    @property
    def lines(self) -> np.ndarray:
        """[N, 3] homogeneous image lines through both ends (unit normal in the first two)."""
        a = np.concatenate([self.endpoints[:, 0], np.ones((len(self), 1))], axis=1)
        b = np.concatenate([self.endpoints[:, 1], np.ones((len(self), 1))], axis=1)
        lines = np.cross(a, b)
        return lines / np.maximum(np.linalg.norm(lines[:, :2], axis=1, keepdims=True), 1e-12)

    def subset(self, keep: np.ndarray) -> Segments:
        return Segments(self.endpoints[keep])


def detect_segments(image: np.ndarray, min_length: float) -> Segments:
    """LSD segments of an RGB or grey image, the ones shorter than `min_length` pixels dropped.

    Args:
        image: [H, W, 3] uint8 RGB or [H, W] uint8 grey.
        min_length: pixels.
    Returns:
        Segments, longest first.
    """
    import cv2

    grey = image if image.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    detector = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    found = detector.detect(np.ascontiguousarray(grey, dtype=np.uint8))[0]
    if found is None:
        return Segments(np.zeros((0, 2, 2)))
    segments = Segments(found.reshape(-1, 2, 2))
    lengths = segments.lengths
    order = np.argsort(-lengths, kind="stable")
    return segments.subset(order[lengths[order] >= min_length])
