"""Image files as the pipeline sees them: RGB uint8, EXIF orientation applied."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageOps

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
"""File suffixes (lower case) taken as images in a scene's images/ folder."""

_EXIF_ORIENTATION = 0x0112
_TRANSPOSING_ORIENTATIONS = {5, 6, 7, 8}


def is_image_file(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in IMAGE_SUFFIXES


def read_rgb(path: Path) -> np.ndarray:
    """Decode an image file.

    Returns:
        [H, W, 3] uint8 RGB, rotated/flipped as its EXIF orientation tag says (grey and
        alpha images are converted to RGB).
    """
    with Image.open(path) as im:
        return np.asarray(ImageOps.exif_transpose(im).convert("RGB"))


def oriented_size(path: Path) -> tuple[int, int]:
    """(width, height) of the image as `read_rgb` returns it, read from the header only."""
    with Image.open(path) as im:
        width, height = im.size
        if im.getexif().get(_EXIF_ORIENTATION) in _TRANSPOSING_ORIENTATIONS:
            return height, width
        return width, height
