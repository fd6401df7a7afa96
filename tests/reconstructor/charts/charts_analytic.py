"""Analytic scenes for the chart tests: cameras in front of a wall, exact depth maps."""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

WIDTH, HEIGHT = 40, 30
WALL_Y = 3.0
"""The wall is the plane y = WALL_Y; the cameras stand at y = 0 and look along +y."""


def wall_camera(x: float, width: int = WIDTH, height: int = HEIGHT, yaw_degrees: float = 0.0) -> Camera:
    """A camera at (x, 0, 1) looking along +y, turned by `yaw_degrees` about the vertical."""
    yaw = np.radians(yaw_degrees)
    eye = np.array([x, 0.0, 1.0])
    target = eye + np.array([np.sin(yaw), np.cos(yaw), 0.0])
    K = intrinsics_from_fov(width, height, 60.0)
    return Camera(K, width, height, look_at(eye, target, np.array([0.0, 0.0, 1.0])), name=f"x{x:+.2f}.png")


def plane_depth(camera: Camera, normal: np.ndarray, offset: float) -> np.ndarray:
    """[H, W] z-depth of the plane normal . X = offset seen by `camera` (inf where parallel)."""
    origin, dirs = camera.pixel_rays()
    normal = np.asarray(normal, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return ((offset - normal @ origin) / (dirs @ normal)).astype(np.float64)


def wall_depth(camera: Camera) -> np.ndarray:
    return plane_depth(camera, np.array([0.0, 1.0, 0.0]), WALL_Y)
