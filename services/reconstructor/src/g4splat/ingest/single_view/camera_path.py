"""Camera paths around a single photo's camera (pure functions, OpenCV axes)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from g4splat_shared.camera import Camera, look_at, rigid_inverse

from g4splat.ingest.single_view.config import CameraPath, SingleViewConfig


def path_centre(camera: Camera, distance: float) -> np.ndarray:
    """[3] the point `distance` along the camera's optical axis."""
    c2w = rigid_inverse(camera.world_to_camera)
    return c2w[:3, 3] + distance * c2w[:3, 2]


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def orbit_cameras(camera: Camera, count: int, distance: float, degrees: float) -> list[Camera]:
    """`count` cameras on the arc about the photo's up axis (-y of its camera) through the path
    centre, each looking at the centre, the photo's own position excluded (angles
    ``degrees * i / count`` for i = 1..count when the arc is closed, else spread to its end)."""
    c2w = rigid_inverse(camera.world_to_camera)
    eye, up = c2w[:3, 3], -c2w[:3, 1]
    centre = path_centre(camera, distance)
    closed = degrees >= 360.0
    steps = np.arange(1, count + 1) / (count + 1 if closed else count)
    cameras = []
    for i, fraction in enumerate(steps):
        position = centre + _rotation_about(up, np.radians(degrees) * fraction) @ (eye - centre)
        cameras.append(replace(camera, world_to_camera=look_at(position, centre, up), name=f"view_{i + 1:03d}"))
    return cameras


def spiral_cameras(camera: Camera, count: int, distance: float, radius_fraction: float) -> list[Camera]:
    """`count` cameras on two turns of a spiral in the photo's image plane (radius
    `radius_fraction * distance`, moving up to half that along the axis), looking at the centre."""
    c2w = rigid_inverse(camera.world_to_camera)
    eye, right, down, forward = c2w[:3, 3], c2w[:3, 0], c2w[:3, 1], c2w[:3, 2]
    centre = path_centre(camera, distance)
    radius = radius_fraction * distance
    cameras = []
    for i in range(count):
        theta = 4 * np.pi * (i + 1) / (count + 1)
        offset = radius * (np.cos(theta) - 1) * right + radius * np.sin(theta) * down
        offset = offset + 0.5 * radius * np.sin(theta / 2) * forward
        position = eye + offset
        cameras.append(replace(camera, world_to_camera=look_at(position, centre, -down), name=f"view_{i + 1:03d}"))
    return cameras


def generated_cameras(camera: Camera, config: SingleViewConfig) -> list[Camera]:
    """The cameras of the views to generate, in path order."""
    if config.path is CameraPath.ORBIT:
        return orbit_cameras(camera, config.views, config.centre_distance, config.orbit_degrees)
    return spiral_cameras(camera, config.views, config.centre_distance, config.spiral_radius)
