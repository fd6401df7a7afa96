"""Frames in and out of See3D's square working size, as the released code prepares them.

References are resized so that the short side is the working size; a non-square one becomes two
square crops (the two ends of its long side), so the model sees all of it. Targets (renders of
novel views) are resized to the square as they are. Completions are resized back to each
target's size and composited with its seen pixels.
"""

from __future__ import annotations

import numpy as np
from PIL import Image


def _resize(image: np.ndarray, width: int, height: int) -> np.ndarray:
    return np.asarray(Image.fromarray(image).resize((width, height), Image.Resampling.BICUBIC))


def reference_squares(image: np.ndarray, size: int) -> list[np.ndarray]:
    """One [size, size, 3] uint8 square for a square photo, else two covering its long side.

    Args:
        image: [H, W, 3] uint8.
    """
    height, width = image.shape[:2]
    if height == width:
        return [_resize(image, size, size)]
    if height > width:
        long_side = int(height * size / width)
        tall = _resize(image, size, long_side)
        return [tall[:size], tall[long_side - size :]]
    long_side = int(width * size / height)
    wide = _resize(image, long_side, size)
    return [wide[:, :size], wide[:, long_side - size :]]


def target_square(image: np.ndarray, seen: np.ndarray, size: int, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """The render and its mask at the working size.

    Args:
        image: [H, W, 3] uint8 render.
        seen: [H, W] bool, True where the render is kept.
        threshold: a resized mask pixel is seen above this fraction of white.
    Returns:
        [size, size, 3] uint8 and [size, size] bool.
    """
    mask = _resize(np.where(seen, 255, 0).astype(np.uint8), size, size)
    return _resize(image, size, size), mask.astype(np.float32) / 255.0 > threshold


def completion_to_target(generated: np.ndarray, render: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """A [size, size, 3] completion back at the target's [H, W, 3], its seen pixels the render's."""
    height, width = render.shape[:2]
    resized = _resize(generated, width, height)
    return np.where(seen[..., None], render, resized)


def to_model_range(images: list[np.ndarray]) -> np.ndarray:
    """[N, 3, S, S] float32 in [-1, 1] from [S, S, 3] uint8 images."""
    stacked = np.stack(images).astype(np.float32) / 127.5 - 1.0
    return stacked.transpose(0, 3, 1, 2)
