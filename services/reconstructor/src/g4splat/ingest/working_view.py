"""One posed or unposed photo taken to the working resolution and to a pinhole camera.

Resizing rescales K (`Camera.resized`); lens distortion is removed by resampling to
`undistorted_camera` (same size, no blank border). Keypoints and ground-truth depth follow the
same two steps so that everything in the ingested scene describes the ingested image.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np
from g4splat_shared.camera import Camera, Distortion
from g4splat_shared.scene_io import undistort_points
from g4splat_shared.scene_io.undistort import UndistortionMaps, undistortion_maps

from g4splat.ingest.images import remap_nearest, resize_depth, resize_rgb, working_size


@dataclass(frozen=True)
class WorkingView:
    """A photo at the working resolution.

    Attributes:
        rgb: [H, W, 3] uint8 (pinhole when a camera was given).
        camera: the pinhole camera of `rgb`, or None for an unposed photo.
        raw_camera: the input camera rescaled to `rgb`'s size, distortion kept (None unposed).
        resized, undistorted: which steps changed the pixels.
    """

    rgb: np.ndarray
    camera: Camera | None
    raw_camera: Camera | None
    resized: bool
    undistorted: bool


def _has_distortion(camera: Camera) -> bool:
    return camera.distortion is not None and not camera.distortion.is_zero()


@functools.lru_cache(maxsize=8)
def _maps_for(width: int, height: int, K: bytes, distortion: Distortion) -> UndistortionMaps:
    intrinsics = np.frombuffer(K, dtype=np.float64).reshape(3, 3)
    return undistortion_maps(Camera(intrinsics, width, height, np.eye(4), distortion=distortion))


def _undistortion_maps(camera: Camera) -> UndistortionMaps:
    """`undistortion_maps(camera)`, computed once per intrinsics: a scene's photos usually share
    one lens, and the maps cost more than the resampling. Their camera carries no pose or name."""
    return _maps_for(camera.width, camera.height, camera.K.tobytes(), camera.distortion)


def _undistort(rgb: np.ndarray, camera: Camera) -> tuple[np.ndarray, Camera]:
    """What `g4splat_shared.scene_io.undistort_image` returns, with cached maps."""
    try:
        import cv2
    except ImportError as err:
        raise ImportError("undistortion needs OpenCV: pip install opencv-python-headless") from err
    maps = _undistortion_maps(camera)
    out = cv2.remap(rgb, maps.map_x, maps.map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(rgb.shape), replace(camera, K=maps.camera.K, distortion=None)


def working_view(rgb: np.ndarray, camera: Camera | None, max_side: int) -> WorkingView:
    """Resize `rgb` [H, W, 3] so its longer side is at most `max_side`, then undistort it.

    Args:
        rgb: the upright photo; its size must equal `camera`'s when a camera is given.
        camera: its camera (with distortion, if any) or None.
        max_side: the working resolution (pixels, longer side).
    """
    height, width = rgb.shape[:2]
    if camera is not None and (camera.width, camera.height) != (width, height):
        raise ValueError(f"image {camera.name!r} is {width}x{height} but its camera is {camera.width}x{camera.height}")
    size = working_size(width, height, max_side)
    resized = size != (width, height)
    pixels = resize_rgb(rgb, size)
    if camera is None:
        return WorkingView(pixels, None, None, resized, False)
    raw = camera.resized(*size) if resized else camera
    if not _has_distortion(raw):
        return WorkingView(pixels, replace(raw, distortion=None), raw, resized, False)
    pixels, pinhole = _undistort(pixels, raw)
    return WorkingView(pixels, pinhole, raw, resized, True)


def working_keypoints(keypoints: np.ndarray, camera: Camera, view: WorkingView) -> np.ndarray:
    """Keypoints of the input image [M, 2] (OpenCV pixels) in the working image; nan where the
    distortion cannot be inverted. Scaled like K is scaled by `Camera.resized`."""
    if view.raw_camera is None:
        raise ValueError("an unposed view has no keypoints")
    scale = np.array([view.raw_camera.width / camera.width, view.raw_camera.height / camera.height])
    scaled = (np.asarray(keypoints, dtype=np.float64).reshape(-1, 2) + 0.5) * scale - 0.5
    return undistort_points(scaled, view.raw_camera) if view.undistorted else scaled


def working_depth(depth: np.ndarray, view: WorkingView) -> np.ndarray:
    """Ground-truth z-depth [H, W] of the input image taken to the working image, nearest
    neighbour throughout (no depth is blended across an edge)."""
    if view.raw_camera is None:
        raise ValueError("an unposed view has no ground-truth depth frame")
    out = resize_depth(depth, (view.raw_camera.width, view.raw_camera.height))
    if not view.undistorted:
        return out
    maps = _undistortion_maps(view.raw_camera)
    return remap_nearest(out, maps.map_x, maps.map_y)
