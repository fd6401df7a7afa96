"""Lens undistortion (OpenCV radial-tangential model) to a pinhole camera of the same size.

The pinhole camera keeps the principal point and the fx/fy ratio and scales both focal
lengths by one factor chosen so that every output pixel samples inside the raw image: no
blank borders, as COLMAP's undistorter does by default, but with the image size unchanged.
`undistort_image` and `undistort_points` both target `undistorted_camera(camera)`.

The point functions are numpy only (Newton's method inverts the distortion); OpenCV is
imported by `undistort_image` alone, to resample the image.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import ModuleType

import numpy as np
from g4splat_shared.camera import Camera, Distortion

NEWTON_ITERATIONS = 20
NEWTON_TOLERANCE = 1e-12
"""Residual (normalised image units) below which an undistorted point counts as converged."""
_BRANCH_SAMPLES = 17


def _cv2() -> ModuleType:
    try:
        import cv2
    except ImportError as err:
        raise ImportError(
            "undistort_image needs OpenCV: pip install 'g4splat-shared[undistort]' "
            "(opencv-python-headless)"
        ) from err
    return cv2


def distort_normalized(xy: np.ndarray, distortion: Distortion) -> np.ndarray:
    """Apply the OpenCV distortion model to normalised image coordinates.

    Args:
        xy: [N, 2] undistorted coordinates (x/z, y/z in camera space).
        distortion: k1, k2, k3 radial and p1, p2 tangential coefficients.
    Returns:
        [N, 2] distorted normalised coordinates.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    x, y = xy[:, 0], xy[:, 1]
    d = distortion
    r2 = x * x + y * y
    radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3))
    xd = x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x)
    yd = y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y
    return np.stack([xd, yd], axis=1)


def _distortion_jacobian(xy: np.ndarray, d: Distortion) -> np.ndarray:
    """[N, 2, 2] derivative of `distort_normalized` at `xy` [N, 2]."""
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3))
    dradial = d.k1 + r2 * (2.0 * d.k2 + 3.0 * r2 * d.k3)
    cross = 2.0 * x * y * dradial + 2.0 * d.p1 * x + 2.0 * d.p2 * y
    J = np.empty((len(xy), 2, 2))
    J[:, 0, 0] = radial + 2.0 * x * x * dradial + 2.0 * d.p1 * y + 6.0 * d.p2 * x
    J[:, 0, 1] = cross
    J[:, 1, 0] = cross
    J[:, 1, 1] = radial + 2.0 * y * y * dradial + 6.0 * d.p1 * y + 2.0 * d.p2 * x
    return J


def _on_monotonic_branch(xy: np.ndarray, d: Distortion) -> np.ndarray:
    """[N] whether the radial map r -> r (1 + k1 r^2 + k2 r^4 + k3 r^6) increases on [0, |xy|].

    Beyond the first radius where it stops increasing the lens model folds over, and Newton
    can converge to a mathematically valid but physically meaningless preimage.
    """
    r2 = (xy**2).sum(axis=1, keepdims=True) * np.linspace(0.0, 1.0, _BRANCH_SAMPLES) ** 2
    slope = 1.0 + r2 * (3.0 * d.k1 + r2 * (5.0 * d.k2 + r2 * 7.0 * d.k3))
    return (slope > 0.0).all(axis=1)


def undistort_normalized(xy_distorted: np.ndarray, distortion: Distortion) -> np.ndarray:
    """Invert `distort_normalized` by Newton's method.

    Args:
        xy_distorted: [N, 2] distorted normalised coordinates.
    Returns:
        [N, 2] undistorted normalised coordinates; nan where the iteration did not converge
        or converged beyond the radius where the distortion polynomial folds over.
    """
    target = np.asarray(xy_distorted, dtype=np.float64).reshape(-1, 2)
    xy = target.copy()
    for _ in range(NEWTON_ITERATIONS):
        residual = target - distort_normalized(xy, distortion)
        J = _distortion_jacobian(xy, distortion)
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (J[:, 1, 1] * residual[:, 0] - J[:, 0, 1] * residual[:, 1]) / det
            dy = (J[:, 0, 0] * residual[:, 1] - J[:, 1, 0] * residual[:, 0]) / det
        xy = xy + np.stack([dx, dy], axis=1)
    error = np.linalg.norm(target - distort_normalized(xy, distortion), axis=1)
    xy[~((error < NEWTON_TOLERANCE) & _on_monotonic_branch(xy, distortion))] = np.nan
    return xy


def _to_normalized(uv: np.ndarray, K: np.ndarray) -> np.ndarray:
    return (np.asarray(uv, dtype=np.float64).reshape(-1, 2) - K[:2, 2]) / np.diag(K)[:2]


def _to_pixels(xy: np.ndarray, K: np.ndarray) -> np.ndarray:
    return xy * np.diag(K)[:2] + K[:2, 2]


def _lens_distortion(camera: Camera) -> Distortion | None:
    """The camera's distortion; None when it has none or all its coefficients are zero."""
    d = camera.distortion
    return None if d is None or d.is_zero() else d


def undistorted_camera(camera: Camera) -> Camera:
    """The pinhole camera (distortion None, same size and pose) that `undistort_image` returns.

    The focal lengths are `camera`'s times the smallest factor for which every output pixel
    centre maps inside the raw image's pixel centres.
    """
    distortion = _lens_distortion(camera)
    if distortion is None:
        return replace(camera, distortion=None)
    w, h = camera.width, camera.height
    along_x = np.linspace(0.0, w - 1.0, max(w, 2))
    along_y = np.linspace(0.0, h - 1.0, max(h, 2))

    def edge(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        xy = undistort_normalized(_to_normalized(np.stack([u, v], axis=1), camera.K), distortion)
        if np.isnan(xy).any():
            raise ValueError(
                f"camera {camera.name!r}: distortion {camera.distortion} is not invertible "
                "over the whole image"
            )
        return xy

    left = edge(np.zeros_like(along_y), along_y)[:, 0].max()
    right = edge(np.full_like(along_y, w - 1.0), along_y)[:, 0].min()
    top = edge(along_x, np.zeros_like(along_x))[:, 1].max()
    bottom = edge(along_x, np.full_like(along_x, h - 1.0))[:, 1].min()
    if not (left < 0.0 < right and top < 0.0 < bottom):
        raise ValueError(f"camera {camera.name!r}: principal point lies outside the image")
    # Output pixel centre u maps to x = (u - cx) / (scale * fx); the extreme centres 0 and
    # w - 1 must stay within [left, right], likewise in y.
    scale = max(
        -camera.cx / (camera.fx * left),
        (w - 1.0 - camera.cx) / (camera.fx * right),
        -camera.cy / (camera.fy * top),
        (h - 1.0 - camera.cy) / (camera.fy * bottom),
    )
    K = camera.K.copy()
    K[0, 0] *= scale
    K[1, 1] *= scale
    return replace(camera, K=K, distortion=None)


def distort_points(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """Pixels of `undistorted_camera(camera)` to the raw (distorted) image's pixels.

    Args:
        uv: [N, 2] pixel coordinates in the undistorted image (OpenCV convention).
    Returns:
        [N, 2] pixel coordinates in the raw image.
    """
    distortion = _lens_distortion(camera)
    if distortion is None:
        return np.asarray(uv, dtype=np.float64).reshape(-1, 2).copy()
    pinhole = undistorted_camera(camera)
    xy = distort_normalized(_to_normalized(uv, pinhole.K), distortion)
    return _to_pixels(xy, camera.K)


def undistort_points(uv: np.ndarray, camera: Camera) -> np.ndarray:
    """Raw (distorted) image pixels to pixels of `undistorted_camera(camera)`.

    Args:
        uv: [N, 2] pixel coordinates in the raw image (OpenCV convention).
    Returns:
        [N, 2] pixel coordinates in the undistorted image; nan where the distortion cannot be
        inverted. A camera without distortion returns `uv` unchanged.
    """
    distortion = _lens_distortion(camera)
    if distortion is None:
        return np.asarray(uv, dtype=np.float64).reshape(-1, 2).copy()
    pinhole = undistorted_camera(camera)
    xy = undistort_normalized(_to_normalized(uv, camera.K), distortion)
    return _to_pixels(xy, pinhole.K)


@dataclass(frozen=True)
class UndistortionMaps:
    """Where each undistorted pixel samples the raw image.

    Attributes:
        map_x, map_y: [H, W] float32 raw-image pixel coordinates (OpenCV `remap` maps).
        camera: the pinhole camera of the undistorted image.
    """

    map_x: np.ndarray
    map_y: np.ndarray
    camera: Camera


def undistortion_maps(camera: Camera) -> UndistortionMaps:
    pinhole = undistorted_camera(camera)
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64),
                       np.arange(camera.height, dtype=np.float64))
    raw = distort_points(np.stack([u.ravel(), v.ravel()], axis=1), camera)
    shape = (camera.height, camera.width)
    return UndistortionMaps(
        map_x=raw[:, 0].reshape(shape).astype(np.float32),
        map_y=raw[:, 1].reshape(shape).astype(np.float32),
        camera=pinhole,
    )


def undistort_image(image: np.ndarray, camera: Camera) -> tuple[np.ndarray, Camera]:
    """Resample a raw image to the pinhole `undistorted_camera(camera)` (bilinear).

    Args:
        image: [H, W] or [H, W, C] (C <= 4), any dtype OpenCV's `remap` takes (uint8, uint16,
            float32, float64); H, W must match the camera.
        camera: the raw image's camera, with its distortion.
    Returns:
        (undistorted image, same shape and dtype; its pinhole camera). A camera without
        distortion returns the image itself and the camera with `distortion=None`.
    """
    if image.shape[:2] != (camera.height, camera.width):
        raise ValueError(
            f"image is {image.shape[1]}x{image.shape[0]} but camera {camera.name!r} is "
            f"{camera.width}x{camera.height}"
        )
    if _lens_distortion(camera) is None:
        return image, replace(camera, distortion=None)
    cv2 = _cv2()
    maps = undistortion_maps(camera)
    out = cv2.remap(image, maps.map_x, maps.map_y, interpolation=cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(image.shape), maps.camera
