"""Targets as ViewCrafter's input videos: ordered along a camera path, cut into clips that each
open with the real photo nearest to them.

ViewCrafter was trained on videos whose first frame is a photo and whose other frames are
point-cloud renders along a smooth camera trajectory, holes black. A request's targets come in
no particular order, so they are chained greedily from the camera nearest a photo to the
nearest remaining one (positions in units of the cameras' spread, plus the angle between view
directions); each clip of `frames - 1` consecutive targets is opened by the photo nearest its
first target, and a short last clip is padded by repeating its last render (a camera that
stops), whose outputs are dropped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from g4splat_shared.camera import Camera


@dataclass(frozen=True)
class Clip:
    """One model input.

    Attributes:
        reference: index of the photo of frame 0 in the request's references, or None when
            the request has none (frame 0 is then the first target's render).
        targets: indices of the targets of frames 1.. in the request, in path order; their
            count is at most `frames - 1` (frames past it repeat the last target).
    """

    reference: int | None
    targets: tuple[int, ...]


def camera_pose(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Centre [3] and viewing direction [3] (unit +z of the camera) in world coordinates."""
    w2c = np.asarray(camera.world_to_camera, dtype=np.float64)
    rotation, translation = w2c[:3, :3], w2c[:3, 3]
    return -rotation.T @ translation, rotation[2] / np.linalg.norm(rotation[2])


def pose_distances(a: Sequence[Camera], b: Sequence[Camera], scale: float) -> np.ndarray:
    """[len(a), len(b)]: centre distance / `scale` + (1 - cosine of the view directions)."""
    ca, da = (np.array(x) for x in zip(*(camera_pose(c) for c in a)))
    cb, db = (np.array(x) for x in zip(*(camera_pose(c) for c in b)))
    return np.linalg.norm(ca[:, None] - cb[None], axis=-1) / scale + (1.0 - da @ db.T)


def plan_clips(references: Sequence[Camera], targets: Sequence[Camera], frames: int) -> list[Clip]:
    """Order `targets` along a path and cut it into clips of `frames - 1`.

    Returns:
        Clips covering every target exactly once.
    """
    if not targets:
        return []
    per_clip = frames - 1
    centres = np.array([camera_pose(c)[0] for c in [*references, *targets]])
    scale = float(np.linalg.norm(centres - centres.mean(axis=0), axis=1).mean()) or 1.0
    between = pose_distances(targets, targets, scale)
    to_photo = pose_distances(references, targets, scale) if references else None

    start = int(np.argmin(to_photo.min(axis=0))) if to_photo is not None else 0
    order = [start]
    left = set(range(len(targets))) - {start}
    while left:
        last = order[-1]
        order.append(min(left, key=lambda j: (between[last, j], j)))
        left.remove(order[-1])

    clips = []
    for begin in range(0, len(order), per_clip):
        chunk = tuple(order[begin : begin + per_clip])
        reference = int(np.argmin(to_photo[:, chunk[0]])) if to_photo is not None else None
        clips.append(Clip(reference=reference, targets=chunk))
    return clips


def clip_frames(
    clip: Clip,
    references: Sequence[np.ndarray],
    targets: Sequence[np.ndarray],
    seen: Sequence[np.ndarray],
    frames: int,
    size: tuple[int, int],
) -> np.ndarray:
    """The frames of `clip` at the model's size.

    Args:
        references: [H_r, W_r, 3] uint8 photos.
        targets: [H, W, 3] uint8 renders; seen: [H, W] bool (False pixels become black).
        frames: frames per clip.
        size: (height, width) of the model.
    Returns:
        [frames, height, width, 3] float32 in [-1, 1].
    """
    renders = [np.where(seen[i][..., None], targets[i], 0).astype(np.uint8) for i in clip.targets]
    first = references[clip.reference] if clip.reference is not None else renders[0]
    sequence = [first, *renders]
    sequence += [renders[-1]] * (frames - len(sequence))
    return np.stack([resize_rgb(image, size) for image in sequence]).astype(np.float32) / 127.5 - 1.0


def resize_rgb(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """[H, W, C] -> [size[0], size[1], C]: area averaging when shrinking, bicubic when growing."""
    height, width = size
    if image.shape[:2] == (height, width):
        return image
    shrink = height * width < image.shape[0] * image.shape[1]
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_CUBIC)


def to_target(frame: np.ndarray, render: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """A generated frame ([h, w, 3] float in [-1, 1]) at the target's size, with the target's
    seen pixels kept: [H, W, 3] uint8."""
    generated = np.clip((frame + 1.0) * 127.5 + 0.5, 0, 255).astype(np.uint8)
    generated = resize_rgb(generated, render.shape[:2])
    return np.where(seen[..., None], render, generated)
