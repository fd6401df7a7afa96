"""The one camera type of the project.

Conventions (fixed; every module relies on them):

- OpenCV camera axes: x right, y down, z forward (the camera looks along +z).
- `world_to_camera` is a 4x4 rigid transform taking world points to camera points:
  ``X_cam = R @ X_world + t``.
- `K` is the 3x3 pinhole intrinsic matrix in pixels. Pixel (u, v) has its centre at the integer
  coordinates (u, v), as in OpenCV. COLMAP puts the centre of the top-left pixel at (0.5, 0.5);
  the COLMAP readers and writers convert.
- Distances are in metres when the scene scale is known.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np


class CameraModel(str, Enum):
    """COLMAP camera models we read. Anything but PINHOLE is undistorted before use."""

    SIMPLE_PINHOLE = "SIMPLE_PINHOLE"
    PINHOLE = "PINHOLE"
    SIMPLE_RADIAL = "SIMPLE_RADIAL"
    RADIAL = "RADIAL"
    OPENCV = "OPENCV"
    FULL_OPENCV = "FULL_OPENCV"  # read and written only with k4 = k5 = k6 = 0 (no rational term)


@dataclass(frozen=True)
class Distortion:
    """OpenCV-style distortion coefficients (k1, k2, p1, p2, k3), zeros where unused.

    SIMPLE_RADIAL fills k1; RADIAL fills k1, k2; OPENCV fills k1, k2, p1, p2; FULL_OPENCV
    also fills k3.
    """

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def coefficients(self) -> np.ndarray:
        """[5] array in OpenCV's order (k1, k2, p1, p2, k3)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3], dtype=np.float64)

    def is_zero(self) -> bool:
        return not np.any(self.coefficients())


@dataclass(frozen=True)
class Camera:
    """A calibrated, posed pinhole camera (optionally with lens distortion).

    Attributes:
        K: [3, 3] intrinsics in pixels.
        width, height: image size in pixels.
        world_to_camera: [4, 4] rigid transform, OpenCV axes.
        name: image name (file name inside `images/`), used as the key in splits.
        distortion: lens distortion of the raw image, or None when the image is pinhole.
    """

    K: np.ndarray
    width: int
    height: int
    world_to_camera: np.ndarray
    name: str = ""
    distortion: Distortion | None = field(default=None)

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        w2c = np.asarray(self.world_to_camera, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"K must be [3, 3], got {K.shape}")
        if w2c.shape != (4, 4):
            raise ValueError(f"world_to_camera must be [4, 4], got {w2c.shape}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "world_to_camera", w2c)

    @property
    def R(self) -> np.ndarray:
        """[3, 3] world-to-camera rotation."""
        return self.world_to_camera[:3, :3]

    @property
    def t(self) -> np.ndarray:
        """[3] world-to-camera translation."""
        return self.world_to_camera[:3, 3]

    @property
    def camera_to_world(self) -> np.ndarray:
        """[4, 4] inverse of `world_to_camera`."""
        return rigid_inverse(self.world_to_camera)

    @property
    def center(self) -> np.ndarray:
        """[3] camera centre in world coordinates."""
        return -self.R.T @ self.t

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    def fov_degrees(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in degrees."""
        fovx = 2.0 * np.degrees(np.arctan(self.width / (2.0 * self.fx)))
        fovy = 2.0 * np.degrees(np.arctan(self.height / (2.0 * self.fy)))
        return float(fovx), float(fovy)

    def with_pose(self, world_to_camera: np.ndarray) -> Camera:
        return replace(self, world_to_camera=np.asarray(world_to_camera, dtype=np.float64))

    def resized(self, width: int, height: int) -> Camera:
        """The same camera for an image resampled to `width` x `height`.

        Pixel centres sit at integer coordinates, so a point at pixel u maps to
        (u + 0.5) * s - 0.5: the principal point shifts by half a pixel of the scale change.
        """
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0, :] *= sx
        K[1, :] *= sy
        K[0, 2] = (self.K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (self.K[1, 2] + 0.5) * sy - 0.5
        return replace(self, K=K, width=int(width), height=int(height))

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points with the pinhole model (distortion ignored).

        Args:
            points_world: [N, 3].
        Returns:
            uv: [N, 2] pixel coordinates; depth: [N] camera-space z (<= 0 means behind).
        """
        return project_points(points_world, self.K, self.world_to_camera)

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Rays through every pixel centre.

        Returns:
            origin: [3] camera centre (world); directions: [H, W, 3] world directions whose
            camera-space z component is 1, so that ``origin + depth * direction`` is the point
            at z-depth `depth`.
        """
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        pix = np.stack([u, v, np.ones_like(u)], axis=-1).astype(np.float64)
        dirs_cam = pix @ np.linalg.inv(self.K).T
        return self.center, dirs_cam @ self.R

    def unproject_depth(self, depth: np.ndarray) -> np.ndarray:
        """Lift a z-depth map to world points.

        Args:
            depth: [H, W] z-depth (not ray length).
        Returns:
            [H, W, 3] world points (meaningless where depth <= 0).
        """
        if depth.shape != (self.height, self.width):
            raise ValueError(f"depth must be [{self.height}, {self.width}], got {depth.shape}")
        origin, dirs = self.pixel_rays()
        return origin + depth[..., None] * dirs


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a [4, 4] rigid transform (or a [..., 4, 4] batch)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ t[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def project_points(
    points_world: np.ndarray, K: np.ndarray, world_to_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection.

    Args:
        points_world: [N, 3]; K: [3, 3]; world_to_camera: [4, 4].
    Returns:
        uv: [N, 2] pixels (nan where depth <= 0); depth: [N] camera z.
    """
    pts = np.asarray(points_world, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be [N, 3], got {pts.shape}")
    cam = pts @ world_to_camera[:3, :3].T + world_to_camera[:3, 3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam @ K.T)[:, :2] / z[:, None]
    uv[z <= 0] = np.nan
    return uv, z


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """World-to-camera [4, 4] for a camera at `eye` looking at `target`, OpenCV axes.

    `up` is the world up direction; the image's y axis (down) points along -up as far as the
    viewing direction allows.
    """
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    up = np.asarray(up, dtype=np.float64)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-8:
        raise ValueError("viewing direction is parallel to the up vector")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.stack([right, down, forward], axis=0)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ eye
    return T


def intrinsics_from_fov(width: int, height: int, fov_x_degrees: float) -> np.ndarray:
    """[3, 3] K with square pixels, principal point at the image centre."""
    f = width / (2.0 * np.tan(np.radians(fov_x_degrees) / 2.0))
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from unit quaternions in (w, x, y, z) order, COLMAP's order.

    Args:
        q: [..., 4]; normalised here, so any non-zero scale is accepted.
    Returns:
        [..., 3, 3] rotation matrices.
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) with w >= 0 from rotation matrices.

    Uses the largest of the four candidate denominators (Shepperd's method), so the result is
    accurate to machine precision for every rotation, including 180-degree ones.

    Args:
        R: [..., 3, 3] rotation matrices.
    Returns:
        [..., 4] quaternions.
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R must be [..., 3, 3], got {R.shape}")
    m = R.reshape(-1, 3, 3)
    trace = np.trace(m, axis1=1, axis2=2)
    diag = np.diagonal(m, axis1=1, axis2=2)
    # 4*w^2, 4*x^2, 4*y^2, 4*z^2 up to the common factor; the largest gives a stable division.
    squares = np.stack([1 + trace, 1 + 2 * diag[:, 0] - trace, 1 + 2 * diag[:, 1] - trace,
                        1 + 2 * diag[:, 2] - trace], axis=1)
    pick = np.argmax(squares, axis=1)
    q = np.empty((m.shape[0], 4))
    for k in range(4):
        sel = pick == k
        r = m[sel]
        s = 2.0 * np.sqrt(squares[sel, k])
        big = s / 4.0
        wx = (r[:, 2, 1] - r[:, 1, 2]) / s
        wy = (r[:, 0, 2] - r[:, 2, 0]) / s
        wz = (r[:, 1, 0] - r[:, 0, 1]) / s
        xy = (r[:, 0, 1] + r[:, 1, 0]) / s
        xz = (r[:, 0, 2] + r[:, 2, 0]) / s
        yz = (r[:, 1, 2] + r[:, 2, 1]) / s
        components = [[big, wx, wy, wz], [wx, big, xy, xz], [wy, xy, big, yz], [wz, xz, yz, big]]
        q[sel] = np.stack(components[k], axis=1)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(R.shape[:-2] + (4,))
