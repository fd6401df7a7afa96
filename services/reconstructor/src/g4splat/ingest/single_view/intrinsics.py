"""The single photo's intrinsics: EXIF focal length when present, else a default field of view."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

_EXIF_IFD = 0x8769
_FOCAL_35MM = 0xA405
_FOCAL_MM = 0x920A
_FOCAL_PLANE_X_RES = 0xA20E
_FOCAL_PLANE_UNIT = 0xA210
_UNIT_MM = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}
_DIAGONAL_35MM = float(np.hypot(36.0, 24.0))


@dataclass(frozen=True)
class PhotoIntrinsics:
    """Attributes:
    K: [3, 3] pixels, at the size given to `photo_intrinsics`, principal point at the centre.
    source: 'exif_35mm', 'exif_focal_plane' or 'default_fov'.
    """

    K: np.ndarray
    source: str


def _exif_focal_px(path: Path) -> tuple[float, str] | None:
    """Focal length in pixels of the file's own resolution, from EXIF, or None."""
    try:
        with Image.open(path) as im:
            width, height = im.size
            exif = im.getexif().get_ifd(_EXIF_IFD)
    except OSError:
        return None
    f35 = exif.get(_FOCAL_35MM)
    if f35 and float(f35) > 0:
        return float(f35) * float(np.hypot(width, height)) / _DIAGONAL_35MM, "exif_35mm"
    focal, xres, unit = exif.get(_FOCAL_MM), exif.get(_FOCAL_PLANE_X_RES), exif.get(_FOCAL_PLANE_UNIT, 2)
    if focal and xres and float(focal) > 0 and float(xres) > 0 and unit in _UNIT_MM:
        return float(focal) * float(xres) / _UNIT_MM[unit], "exif_focal_plane"
    return None


def photo_intrinsics(path: Path, width: int, height: int, default_fov_degrees: float) -> PhotoIntrinsics:
    """K of the photo at `path` once stored at (width, height), square pixels.

    The 35 mm-equivalent focal length is scaled by the image diagonal (as EXIF defines it);
    without EXIF, the longer side spans `default_fov_degrees`.
    """
    with Image.open(path) as im:
        stored_w, stored_h = im.size
    exif = _exif_focal_px(path)
    if exif is not None:
        # Orientation may swap the sides; the diagonal and the scale do not change.
        scale = max(width, height) / max(stored_w, stored_h)
        focal, source = exif[0] * scale, exif[1]
    else:
        focal = max(width, height) / (2.0 * np.tan(np.radians(default_fov_degrees) / 2.0))
        source = "default_fov"
    K = np.array([[focal, 0.0, (width - 1) / 2.0], [0.0, focal, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
    return PhotoIntrinsics(K=K, source=source)
