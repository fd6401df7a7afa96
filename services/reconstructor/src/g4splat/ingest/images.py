"""Photos as ingest handles them: decoded upright, resized to the working size, written back."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_with
from PIL import Image, ImageOps, UnidentifiedImageError

_JPEG_SUFFIXES = (".jpg", ".jpeg")
_EXIF_ORIENTATION = 0x0112


class UnreadableImage(ValueError):
    """A file that does not decode as an image."""


@dataclass(frozen=True)
class Photo:
    """A decoded photo.

    Attributes:
        rgb: [H, W, 3] uint8, upright (EXIF orientation applied).
        exif: the EXIF block with the orientation tag removed (focal length and camera model
            stay, COLMAP reads them), or None.
        reoriented: whether the EXIF orientation moved pixels (the file differs from `rgb`).
    """

    rgb: np.ndarray
    exif: bytes | None
    reoriented: bool = False

    @property
    def size(self) -> tuple[int, int]:
        """(width, height)."""
        return self.rgb.shape[1], self.rgb.shape[0]


def read_photo(path: Path) -> Photo:
    """Decode `path` upright (PIL `ImageOps.exif_transpose`).

    Raises:
        UnreadableImage: the file is not an image PIL can decode, or is truncated.
    """
    try:
        with Image.open(path) as im:
            reoriented = im.getexif().get(_EXIF_ORIENTATION, 1) != 1
            upright = ImageOps.exif_transpose(im)
            rgb = np.asarray(upright.convert("RGB"))
            exif = upright.info.get("exif") or None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise UnreadableImage(f"{path.name}: {exc}") from None
    return Photo(rgb=rgb, exif=exif, reoriented=reoriented)


def working_size(width: int, height: int, max_side: int) -> tuple[int, int]:
    """(width, height) with the longer side at most `max_side`, aspect ratio kept (rounded)."""
    longer = max(width, height)
    if longer <= max_side:
        return width, height
    scale = max_side / longer
    return max(1, round(width * scale)), max(1, round(height * scale))


def resize_rgb(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """[H, W, 3] uint8 resampled to `size` (width, height) with a Lanczos filter (antialiased)."""
    if (rgb.shape[1], rgb.shape[0]) == tuple(size):
        return rgb
    return np.asarray(Image.fromarray(rgb).resize(size, Image.Resampling.LANCZOS))


def resize_depth(depth: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """[H, W] float32 depth at `size` (width, height), nearest neighbour so no depth is invented."""
    if (depth.shape[1], depth.shape[0]) == tuple(size):
        return depth
    out = Image.fromarray(depth.astype(np.float32), mode="F").resize(size, Image.Resampling.NEAREST)
    return np.asarray(out, dtype=np.float32)


def write_photo(path: Path, rgb: np.ndarray, *, jpeg_quality: int, exif: bytes | None = None) -> Path:
    """Write [H, W, 3] uint8 to `path` (JPEG or PNG by suffix), atomically."""
    path = Path(path)
    image = Image.fromarray(rgb)
    if path.suffix.lower() in _JPEG_SUFFIXES:
        options = {"quality": jpeg_quality, "subsampling": 0}
        if exif:
            options["exif"] = exif
        return atomic_write_with(path, lambda tmp: image.save(tmp, format="JPEG", **options))
    return atomic_write_with(path, lambda tmp: image.save(tmp, format="PNG"))


def remap_nearest(values: np.ndarray, map_x: np.ndarray, map_y: np.ndarray) -> np.ndarray:
    """values[round(map_y), round(map_x)] per output pixel, 0 where the map leaves the image.

    Args:
        values: [H, W] array; map_x, map_y: [H', W'] source pixel coordinates (OpenCV convention).
    """
    ix = np.rint(map_x).astype(np.int64)
    iy = np.rint(map_y).astype(np.int64)
    inside = (ix >= 0) & (ix < values.shape[1]) & (iy >= 0) & (iy < values.shape[0])
    out = np.zeros(map_x.shape, dtype=values.dtype)
    out[inside] = values[iy[inside], ix[inside]]
    return out
