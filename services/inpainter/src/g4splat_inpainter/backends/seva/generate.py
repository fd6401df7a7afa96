"""Generate target views from reference photos and cameras: plan the forwards, resize to the
working size, run them, resize the outputs back to each target's size."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from g4splat_shared.camera import Camera

from g4splat_inpainter.backends.seva.chunking import plan_forwards
from g4splat_inpainter.backends.seva.config import SevaSampling
from g4splat_inpainter.backends.seva.pipeline import ForwardFrames, SevaModels, sample_forward


def working_size(width: int, height: int, max_short_side: int, multiple: int) -> tuple[int, int]:
    """(W, H) of the frames inside the model: the short side `max_short_side` or the image's
    own, rounded down to `multiple` (at least `multiple`), the long side in proportion,
    rounded to `multiple`."""
    short, long = sorted((width, height))
    side = max(multiple, min(max_short_side, short) // multiple * multiple)
    other = max(multiple, round(side * long / short / multiple) * multiple)
    return (side, other) if width <= height else (other, side)


def normalised_K(camera: Camera) -> np.ndarray:
    """[3, 3] intrinsics divided by the image size (row 0 by W, row 1 by H): unchanged by resizing.

    SEVA puts pixel centres at half-integers (the top-left pixel's at (0.5, 0.5)); our cameras
    at integers, so the principal point moves by half a pixel first.
    """
    K = np.asarray(camera.K, dtype=np.float64).copy()
    K[:2, 2] += 0.5
    K[0] /= camera.width
    K[1] /= camera.height
    return K


def _to_model(image: np.ndarray, width: int, height: int) -> torch.Tensor:
    """[H', W', 3] uint8 -> [3, height, width] in [-1, 1]."""
    x = torch.from_numpy(np.array(image, dtype=np.uint8)).permute(2, 0, 1)[None].float() / 127.5 - 1
    return F.interpolate(x, size=(height, width), mode="bicubic", antialias=True, align_corners=False)[0].clamp(-1, 1)


def _to_image(x: torch.Tensor, width: int, height: int) -> np.ndarray:
    """[3, H, W] in [-1, 1] -> [height, width, 3] uint8."""
    x = F.interpolate(x[None], size=(height, width), mode="bicubic", antialias=True, align_corners=False)[0]
    return ((x.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8).permute(1, 2, 0).numpy()


def generate_views(
    models: SevaModels,
    sampling: SevaSampling,
    reference_images: list[np.ndarray],
    references: list[Camera],
    targets: list[Camera],
    steps: int,
    generator: torch.Generator,
    guidance: float | None = None,
) -> list[np.ndarray]:
    """The target views SEVA generates from the references.

    Args:
        reference_images: [H_r, W_r, 3] uint8 per reference.
        references, targets: their cameras (OpenCV, world-to-camera).
        steps: Euler steps per forward.
        guidance: CFG scale of every forward; None: `sampling`'s (one pass: `cfg`; two passes:
            `cfg_two_pass`).
    Returns:
        One [H_t, W_t, 3] uint8 image per target.
    """
    if len(reference_images) != len(references) or not references or not targets:
        raise ValueError("need one image per reference, at least one reference and one target")
    cameras = [*references, *targets]
    W, H = working_size(targets[0].width, targets[0].height, sampling.max_short_side, sampling.size_multiple)
    c2w = torch.from_numpy(np.stack([np.linalg.inv(c.world_to_camera) for c in cameras])).float()
    K = torch.from_numpy(np.stack([normalised_K(c) for c in cameras])).float()
    frames: dict[int, torch.Tensor] = {i: _to_model(im, W, H) for i, im in enumerate(reference_images)}
    T = sampling.frames_per_forward
    forwards = plan_forwards(c2w[:, :3, 3].numpy(), len(references), T, min(sampling.max_references, T - 2))
    two_pass = len(forwards) > 1
    for forward in forwards:
        order = forward.frames()
        is_input = torch.tensor([i < len(forward.inputs) for i in range(T)])
        images = torch.stack([frames[i] if i in frames else torch.zeros(3, H, W) for i in order])
        if guidance is not None:
            cfg = guidance
        elif two_pass:
            cfg = sampling.cfg_two_pass[0] if forward.first_pass else sampling.cfg_two_pass[1]
        else:
            cfg = sampling.cfg
        out = sample_forward(
            models,
            ForwardFrames(images=images, input_mask=is_input, c2w=c2w[order], K_normalised=K[order], all_c2w=c2w),
            sampling,
            steps,
            cfg,
            generator,
        )
        for slot, frame in enumerate(order[len(forward.inputs) : len(forward.inputs) + len(forward.outputs)]):
            frames[frame] = out[len(forward.inputs) + slot]
    offset = len(references)
    return [_to_image(frames[offset + i], t.width, t.height) for i, t in enumerate(targets)]
