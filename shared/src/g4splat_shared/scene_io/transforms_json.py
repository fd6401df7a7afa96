"""instant-ngp / nerfstudio `transforms.json`: camera-to-world poses in OpenGL axes.

Conventions of the file, converted on read and write:

- `transform_matrix` is camera-to-world with OpenGL camera axes (x right, y up, z backward);
  ours are OpenCV (x right, y down, z forward) world-to-camera. The conversion flips the
  camera's y and z axes.
- `cx`, `cy` follow the same pixel convention as COLMAP (instant-ngp's colmap2nerf copies
  COLMAP's values; nerfstudio casts rays through pixel centres at `i + 0.5`), so they are
  0.5 px larger than our `Camera.K`'s.
- Intrinsics (`fl_x`, `fl_y`, `cx`, `cy`, `w`, `h`, `camera_angle_x`, `camera_angle_y`, `k1`,
  `k2`, `k3`, `p1`, `p2`) are read from the top level and may be overridden per frame.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.camera import Camera, Distortion, rigid_inverse
from g4splat_shared.scene_io.images import IMAGE_SUFFIXES, oriented_size

TRANSFORMS_PIXEL_OFFSET = 0.5
"""Added to our principal point (OpenCV convention) to get the file's `cx`, `cy`."""

OPENGL_FROM_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])
"""Right-multiplying a camera-to-world matrix by this swaps OpenCV and OpenGL camera axes."""

_INTRINSIC_KEYS = (
    "fl_x", "fl_y", "cx", "cy", "w", "h", "camera_angle_x", "camera_angle_y",
    "k1", "k2", "k3", "k4", "p1", "p2", "camera_model",
)
_PERSPECTIVE_MODELS = {"OPENCV", "PINHOLE", "SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"}
_ROTATION_TOLERANCE = 1e-4


@dataclass(frozen=True)
class TransformsFrame:
    """One frame of a transforms.json.

    Attributes:
        camera: the frame's camera, OpenCV axes; `camera.name` is the image's file name.
        image_path: absolute path of the image, resolved relative to the json's folder.
    """

    camera: Camera
    image_path: Path


def _resolve_image(folder: Path, file_path: str) -> Path:
    path = (folder / file_path).resolve()
    if path.suffix or path.exists():
        return path
    # The original NeRF synthetic scenes store file paths without their extension.
    for suffix in IMAGE_SUFFIXES:
        candidate = path.with_name(path.name + suffix)
        if candidate.exists():
            return candidate
    return path


def _camera_to_world(matrix: Any, where: str) -> np.ndarray:
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4):
        raise ValueError(f"{where}: transform_matrix must be 4x4 or 3x4, got {m.shape}")
    R = m[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > _ROTATION_TOLERANCE or np.linalg.det(R) < 0:
        raise ValueError(f"{where}: transform_matrix is not a rigid transform (scaled or mirrored)")
    return m


def _camera_from(intrinsics: dict[str, Any], c2w_gl: np.ndarray, name: str, image: Path,
                 where: str) -> Camera:
    model = intrinsics.get("camera_model", "OPENCV")
    if model not in _PERSPECTIVE_MODELS:
        raise ValueError(f"{where}: camera_model {model!r} is not a perspective (OpenCV) model")
    if float(intrinsics.get("k4", 0.0)) != 0.0:
        raise ValueError(f"{where}: k4 belongs to fisheye models, which are not supported")
    if "w" in intrinsics and "h" in intrinsics:
        width, height = int(intrinsics["w"]), int(intrinsics["h"])
    elif image.exists():
        width, height = oriented_size(image)
    else:
        raise ValueError(f"{where}: no w/h in the file and image {image} is missing")
    if "fl_x" in intrinsics:
        fx = float(intrinsics["fl_x"])
    elif "camera_angle_x" in intrinsics:
        fx = 0.5 * width / math.tan(0.5 * float(intrinsics["camera_angle_x"]))
    else:
        raise ValueError(f"{where}: neither fl_x nor camera_angle_x is given")
    if "fl_y" in intrinsics:
        fy = float(intrinsics["fl_y"])
    elif "camera_angle_y" in intrinsics:
        fy = 0.5 * height / math.tan(0.5 * float(intrinsics["camera_angle_y"]))
    else:
        fy = fx
    cx = float(intrinsics.get("cx", width / 2.0)) - TRANSFORMS_PIXEL_OFFSET
    cy = float(intrinsics.get("cy", height / 2.0)) - TRANSFORMS_PIXEL_OFFSET
    distortion = Distortion(
        **{k: float(intrinsics.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2", "k3")}
    )
    return Camera(
        K=np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]),
        width=width,
        height=height,
        world_to_camera=rigid_inverse(c2w_gl @ OPENGL_FROM_OPENCV),
        name=name,
        distortion=None if distortion.is_zero() else distortion,
    )


def read_transforms_json(path: Path, skip_missing_images: bool = True) -> list[TransformsFrame]:
    """Read the frames of a transforms.json, in file order.

    Args:
        path: the json file.
        skip_missing_images: drop frames whose image file does not exist (published scenes
            often list more frames than they ship images for); False keeps them.
    Returns:
        One `TransformsFrame` per kept frame.
    Raises:
        ValueError: malformed file, non-rigid pose, a non-perspective camera model, missing
            intrinsics, or two frames with the same image name.
    """
    path = Path(path)
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("frames"), list):
        raise ValueError(f"{path}: expected an object with a 'frames' list")
    shared = {k: meta[k] for k in _INTRINSIC_KEYS if k in meta}
    frames, names = [], set()
    for index, frame in enumerate(meta["frames"]):
        where = f"{path} frame {index}"
        if not (isinstance(frame, dict) and {"file_path", "transform_matrix"} <= frame.keys()):
            raise ValueError(f"{where}: needs file_path and transform_matrix")
        image = _resolve_image(path.parent, str(frame["file_path"]))
        if skip_missing_images and not image.exists():
            continue
        if image.name in names:
            raise ValueError(f"{where}: image name {image.name!r} appears twice")
        names.add(image.name)
        intrinsics = {**shared, **{k: frame[k] for k in _INTRINSIC_KEYS if k in frame}}
        c2w = _camera_to_world(frame["transform_matrix"], where)
        camera = _camera_from(intrinsics, c2w, image.name, image, where)
        frames.append(TransformsFrame(camera, image))
    return frames


def _intrinsics_of(camera: Camera) -> dict[str, Any]:
    if camera.K[0, 1] != 0.0 or camera.K[1, 0] != 0.0:
        raise ValueError(f"camera {camera.name!r}: transforms.json cannot store a skewed K")
    d = camera.distortion or Distortion()
    fov_x, fov_y = camera.fov_degrees()
    return {
        "camera_model": "OPENCV",
        "fl_x": camera.fx,
        "fl_y": camera.fy,
        "cx": camera.cx + TRANSFORMS_PIXEL_OFFSET,
        "cy": camera.cy + TRANSFORMS_PIXEL_OFFSET,
        "w": camera.width,
        "h": camera.height,
        "camera_angle_x": math.radians(fov_x),
        "camera_angle_y": math.radians(fov_y),
        "k1": d.k1,
        "k2": d.k2,
        "k3": d.k3,
        "p1": d.p1,
        "p2": d.p2,
    }


def write_transforms_json(path: Path, cameras: Sequence[Camera], image_dir: str = "images") -> None:
    """Write `cameras` as a transforms.json (atomically), frames in the given order.

    Intrinsics go to the top level when all cameras share them, else into each frame.
    `file_path` of each frame is `image_dir/camera.name`, relative to the json's folder.
    """
    if not cameras:
        raise ValueError("write_transforms_json needs at least one camera")
    intrinsics = [_intrinsics_of(c) for c in cameras]
    shared = all(i == intrinsics[0] for i in intrinsics)
    meta: dict[str, Any] = dict(intrinsics[0]) if shared else {}
    frames = []
    for camera, own in zip(cameras, intrinsics):
        if not camera.name:
            raise ValueError("every camera needs a name (its image file name)")
        frame: dict[str, Any] = {
            "file_path": f"{image_dir}/{camera.name}" if image_dir else camera.name,
            "transform_matrix": (camera.camera_to_world @ OPENGL_FROM_OPENCV).tolist(),
        }
        if not shared:
            frame.update(own)
        frames.append(frame)
    meta["frames"] = frames
    atomic_write_json(path, meta)
