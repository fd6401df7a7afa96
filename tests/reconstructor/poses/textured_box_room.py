"""An analytic, textured box room seen from inside: images, depth and the true surface.

Each of the six faces carries its own smooth multi-octave noise texture, which SIFT finds
features on; depth is the exact ray-box exit distance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from PIL import Image
from scipy import ndimage

LO = np.array([-2.0, -1.5, 0.0])
HI = np.array([2.0, 1.5, 2.5])
TEXELS_PER_METRE = 60.0


def noise_texture(seed: int, size: int = 256) -> np.ndarray:
    """[size, size, 3] periodic noise in [0, 1]."""
    rng = np.random.default_rng(seed)
    tex = np.zeros((size, size, 3))
    for cells, amplitude in ((8, 1.0), (16, 0.6), (32, 0.4), (64, 0.3)):
        grid = rng.uniform(-1, 1, (cells, cells, 3))
        tex += amplitude * ndimage.zoom(grid, (size / cells, size / cells, 1), order=1, mode="grid-wrap")
    return (tex - tex.min()) / np.ptp(tex)


_TEXTURES = [noise_texture(seed) for seed in range(6)]


def render(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(rgb [H, W, 3] float in [0, 1], z-depth [H, W] float32) of the room from `camera`."""
    origin, dirs = camera.pixel_rays()
    with np.errstate(divide="ignore"):
        t_lo = (LO - origin) / dirs
        t_hi = (HI - origin) / dirs
    t_exit = np.where(np.isfinite(t_lo), np.maximum(t_lo, t_hi), np.inf)
    axis = np.argmin(t_exit, axis=-1)
    t = np.take_along_axis(t_exit, axis[..., None], -1)[..., 0]
    points = origin + t[..., None] * dirs
    positive = np.take_along_axis(dirs, axis[..., None], -1)[..., 0] > 0
    face = 2 * axis + positive
    rgb = np.zeros(points.shape)
    for f in range(6):
        mask = face == f
        in_plane = [i for i in range(3) if i != f // 2]
        coords = points[mask][:, in_plane] * TEXELS_PER_METRE
        for c in range(3):
            rgb[mask, c] = ndimage.map_coordinates(
                _TEXTURES[f][..., c], [coords[:, 0], coords[:, 1]], order=1, mode="grid-wrap"
            )
    return rgb, t.astype(np.float32)


def distance_to_surface(points: np.ndarray) -> np.ndarray:
    """[N] unsigned distance of points to the nearest face plane of the room."""
    return np.minimum(np.abs(points - LO), np.abs(HI - points)).min(axis=1)


def cameras(count: int, width: int = 320, height: int = 240, fov_degrees: float = 70.0) -> list[Camera]:
    """Cameras on an arc inside the room, looking outward at the walls, 1.4 m high."""
    K = intrinsics_from_fov(width, height, fov_degrees)
    out = []
    for i in range(count):
        angle = -0.6 + 1.2 * i / max(count - 1, 1)
        eye = np.array([-0.9 + 0.5 * i / max(count - 1, 1), -0.6 + 1.0 * i / max(count - 1, 1), 1.4])
        target = eye + np.array([np.cos(angle), np.sin(angle), -0.25])
        w2c = look_at(eye, target, np.array([0.0, 0.0, 1.0]))
        out.append(Camera(K, width, height, w2c, name=f"view_{i:03d}.png"))
    return out


def write_images(folder: Path, cams: list[Camera]) -> dict[str, np.ndarray]:
    """Render `cams` into `folder`/<name>; returns name -> depth."""
    folder.mkdir(parents=True, exist_ok=True)
    depths = {}
    for cam in cams:
        rgb, depth = render(cam)
        Image.fromarray((rgb * 255 + 0.5).astype(np.uint8)).save(folder / cam.name)
        depths[cam.name] = depth
    return depths
