"""Microsoft 7-Scenes RGB-D frames, as shipped in naver/kapture's samples.

kapture's `samples/7scenes/microsoft/<scene>/` keeps the dataset's original layout (its
import script converts it to kapture's own tree), and that layout is what this reads:

    <scene>/seq-NN/frame-NNNNNN.color.jpg   640x480 colour (not registered to depth)
    <scene>/seq-NN/frame-NNNNNN.depth.png   640x480 uint16 depth in millimetres, 65535 invalid
    <scene>/seq-NN/frame-NNNNNN.pose.txt    4x4 camera-to-world (KinectFusion ground truth)

The poses and the published intrinsics belong to the depth camera, in OpenCV axes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.camera import Camera, rigid_inverse
from PIL import Image

SEVEN_SCENES_WIDTH = 640
SEVEN_SCENES_HEIGHT = 480
SEVEN_SCENES_DEPTH_K = np.array([[585.0, 0.0, 320.0], [0.0, 585.0, 240.0], [0.0, 0.0, 1.0]])
"""Published 7-Scenes depth intrinsics (fx = fy = 585 px, principal point at the centre)."""
DEPTH_INVALID_MM = 65535
_FRAME = re.compile(r"frame-(\d+)\.pose\.txt")
_ROTATION_TOLERANCE = 1e-3


@dataclass(frozen=True)
class RgbdFrame:
    """One 7-Scenes frame.

    Attributes:
        name: "seq-NN/frame-NNNNNN", unique within the scene.
        camera: the depth camera (published intrinsics, ground-truth world-to-camera pose).
        color_path, depth_path: the frame's files.
    """

    name: str
    camera: Camera
    color_path: Path
    depth_path: Path


def read_pose_txt(path: Path) -> np.ndarray:
    """[4, 4] camera-to-world matrix of a 7-Scenes pose file, re-orthonormalised.

    The files store the rotation to 7-8 digits; projecting it back onto SO(3) keeps
    `rigid_inverse` exact.
    """
    c2w = np.loadtxt(path, dtype=np.float64)
    if c2w.shape != (4, 4):
        raise ValueError(f"{path}: expected a 4x4 matrix, got {c2w.shape}")
    R = c2w[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > _ROTATION_TOLERANCE:
        raise ValueError(f"{path}: the rotation part is not orthonormal")
    u, _, vt = np.linalg.svd(R)
    c2w[:3, :3] = u @ vt
    return c2w


def read_seven_scenes(root: Path) -> list[RgbdFrame]:
    """Every frame of a 7-Scenes scene folder (the one holding seq-NN/), sorted by name."""
    root = Path(root)
    sequences = sorted(p for p in root.glob("seq-*") if p.is_dir())
    if not sequences:
        raise ValueError(f"{root}: no seq-NN folders (not a 7-Scenes scene)")
    frames = []
    for seq in sequences:
        for pose_path in sorted(seq.glob("frame-*.pose.txt")):
            match = _FRAME.fullmatch(pose_path.name)
            if match is None:
                continue
            stem = f"frame-{match.group(1)}"
            depth_path = seq / f"{stem}.depth.png"
            color_path = seq / f"{stem}.color.png"
            if not color_path.exists():
                color_path = seq / f"{stem}.color.jpg"
            if not depth_path.exists():
                raise ValueError(f"{pose_path}: no matching {depth_path.name}")
            camera = Camera(
                K=SEVEN_SCENES_DEPTH_K.copy(),
                width=SEVEN_SCENES_WIDTH,
                height=SEVEN_SCENES_HEIGHT,
                world_to_camera=rigid_inverse(read_pose_txt(pose_path)),
                name=f"{seq.name}/{stem}",
            )
            frames.append(RgbdFrame(camera.name, camera, color_path, depth_path))
    return frames


def read_depth_png_mm(path: Path, invalid: int = DEPTH_INVALID_MM) -> np.ndarray:
    """A 16-bit millimetre depth PNG as metres.

    Returns:
        [H, W] float32 z-depth in metres, 0 where unknown (0 or `invalid` in the file).
    """
    with Image.open(path) as im:
        raw = np.asarray(im)
    if raw.ndim != 2 or raw.dtype not in (np.uint16, np.int32, np.uint32):
        raise ValueError(
            f"{path}: expected a single-channel 16-bit depth PNG, got {raw.dtype} {raw.shape}"
        )
    depth = raw.astype(np.float32) / 1000.0
    depth[raw == invalid] = 0.0
    return depth
