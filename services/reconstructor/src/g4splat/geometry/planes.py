"""Planes seen from a camera: pixel rays, the plane in camera coordinates, ray/plane depth.

A plane is (n, d) with |n| = 1: the points x on it satisfy n . x = d (world frame). OpenCV
camera axes, world-to-camera [4, 4] extrinsics, pixel centres at integer coordinates. Pure
numpy functions; shapes in each docstring.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class OrientedPlane(Protocol):
    """Any plane with a unit `normal` [3] and an `offset` d (n . x = d)."""

    @property
    def normal(self) -> np.ndarray: ...

    @property
    def offset(self) -> float: ...


def camera_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """[H, W, 3] camera-frame rays K^-1 (u, v, 1) through pixel centres (z component 1).

    General intrinsics: skew and an off-centre principal point are honoured.
    """
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)
    return pix @ np.linalg.inv(np.asarray(K, dtype=np.float64)).T


def plane_in_camera(plane: OrientedPlane, world_to_camera: np.ndarray) -> tuple[np.ndarray, float]:
    """(n_c [3], d_c): the plane n . x = d in camera coordinates, n_c . x_c = d_c."""
    R, t = world_to_camera[:3, :3], world_to_camera[:3, 3]
    n_c = R @ plane.normal
    return n_c, float(plane.offset + n_c @ t)


def ray_plane_depth(
    plane: OrientedPlane,
    K: np.ndarray,
    world_to_camera: np.ndarray,
    width: int,
    height: int,
    *,
    min_ray_cosine: float,
) -> np.ndarray:
    """Z-depth at which every pixel's ray meets `plane`.

    With ray r = K^-1 (u, v, 1) and the plane n_c . x = d_c in camera coordinates, the
    intersection is x = z r with z = d_c / (n_c . r).

    Args:
        plane: world plane.
        K: [3, 3] intrinsics; world_to_camera: [4, 4]; width, height: image size.
        min_ray_cosine: rays meeting the plane at |cos(ray, normal)| below this are grazing.
    Returns:
        [H, W] float32 z-depth; NaN where the intersection is behind the camera (z <= 0) or
        the ray is grazing. Never 0.
    """
    rays = camera_rays(K, width, height)
    n_c, d_c = plane_in_camera(plane, np.asarray(world_to_camera, dtype=np.float64))
    denom = rays @ n_c
    cosine = np.abs(denom) / np.linalg.norm(rays, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = d_c / denom
    z[(cosine < min_ray_cosine) | ~(z > 0)] = np.nan
    return z.astype(np.float32)


def plane_normals_camera(plane: OrientedPlane, world_to_camera: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """[H, W, 3] the plane's camera-frame unit normal at each pixel, flipped to face the camera
    (n . ray < 0) pixel by pixel, as a surface seen from the camera's side."""
    rays = camera_rays(K, width, height)
    n_c, _ = plane_in_camera(plane, np.asarray(world_to_camera, dtype=np.float64))
    n = np.broadcast_to(n_c, rays.shape).copy()
    away = (rays @ n_c) > 0
    n[away] = -n_c
    return n.astype(np.float32)
