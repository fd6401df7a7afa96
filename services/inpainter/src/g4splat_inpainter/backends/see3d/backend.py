"""The See3D inpaint backend: a request's references and targets through the multi-view sampler.

All frames of a request go through the model together (K reference squares + M targets), as the
released code does, unless the runtime's memory budget is smaller: then the targets are split
into groups that each carry every reference (and, by default, the previous group's last
completion, so that the groups agree).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest

from g4splat_inpainter.backends.base import BackendUnavailable, checked_weights_folder
from g4splat_inpainter.backends.see3d import preprocess
from g4splat_inpainter.backends.see3d.config import See3DSettings
from g4splat_inpainter.backends.see3d.models import load_models, random_models
from g4splat_inpainter.backends.see3d.sampler import See3DModels, sample
from g4splat_inpainter.backends.see3d.weights import check_weights, unet_dir
from g4splat_inpainter.runtime import RuntimeOptions

# Memory model of one group, from the parts' sizes at fp16 (about 4 GB of weights for UNet, VAE,
# text and image towers) and an estimate per 512 px frame of the CFG batch's activations.
# scripts/gpu_check.py measures the real peak; it is the number to tune these against.
WEIGHTS_GB = 4.5
FRAME_GB_AT_512 = 1.2


def frames_per_group(budget_gb: float | None, image_size: int, dtype_bytes: int, offload: bool) -> int | None:
    """Most frames (references + targets) one forward may hold within `budget_gb`; None: no limit."""
    if budget_gb is None:
        return None
    scale = (image_size / 512) ** 2 * dtype_bytes / 2
    weights = 0.0 if offload else WEIGHTS_GB * dtype_bytes / 2
    return max(1, math.floor((budget_gb - weights) / (FRAME_GB_AT_512 * scale)))


def target_groups(num_targets: int, num_references: int, max_frames: int | None, carry: bool) -> list[list[int]]:
    """Target indices of each forward pass: all at once when they fit, else consecutive groups
    leaving room for the references (and for the carried completion after the first group)."""
    if max_frames is None or num_references + num_targets <= max_frames:
        return [list(range(num_targets))]
    first = max(1, max_frames - num_references)
    later = max(1, first - (1 if carry else 0))
    groups, start = [list(range(min(first, num_targets)))], min(first, num_targets)
    while start < num_targets:
        groups.append(list(range(start, min(start + later, num_targets))))
        start += later
    return groups


class Backend:
    """See3D behind the inpaint protocol; masks: 255 = seen (kept), as See3D's 1 = keep."""

    name = InpainterBackend.SEE3D

    def __init__(self, settings: See3DSettings | None = None) -> None:
        self.settings = settings
        self.models: See3DModels | None = None

    def load(self, weights_dir: Path | None, runtime: RuntimeOptions) -> None:
        settings = self.settings or See3DSettings()
        folder = checked_weights_folder(self.name, weights_dir, check_weights)
        if not (folder / unet_dir(settings.unet)).is_dir():
            raise BackendUnavailable(
                f"inpainter 'see3d' is set to the {settings.unet.value} UNet (G4SPLAT_SEE3D_UNET) but "
                f"{folder / unet_dir(settings.unet)} does not exist"
            )
        self.settings = settings
        self.models = load_models(folder, settings.unet, runtime)

    @classmethod
    def from_random(cls, size: str, runtime: RuntimeOptions, seed: int = 0) -> Backend:
        """A loaded backend with random weights at `size` ('tiny' or 'full')."""
        backend = cls(See3DSettings())
        backend.models = random_models(size, runtime, seed)
        return backend

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]:
        if self.models is None or self.settings is None:
            raise RuntimeError("See3D backend used before load")
        settings, runtime = self.settings, self.models.runtime
        size = settings.image_size
        references = [square for image in images.references for square in preprocess.reference_squares(image, size)]
        squares = [preprocess.target_square(r, s, size, settings.mask_threshold) for r, s in zip(images.targets, images.seen)]
        steps = request.parameters.num_inference_steps or settings.num_inference_steps
        guidance = request.parameters.guidance_scale
        guidance = settings.guidance_scale if guidance is None else guidance
        generator = runtime.generator(request.seed)
        dtype_bytes = torch.empty(0, dtype=runtime.torch_dtype()).element_size()
        limit = frames_per_group(runtime.memory_budget_gb, size, dtype_bytes, runtime.cpu_offload)
        generated: dict[int, np.ndarray] = {}
        carried: tuple[np.ndarray, np.ndarray] | None = None
        for group in target_groups(len(squares), len(references), limit, settings.carry_last_completion):
            frames = [*references]
            masks = [np.ones((size, size), dtype=bool)] * len(references)
            members = [squares[i] for i in group]
            if carried is not None:
                members.insert(0, carried)
            frames += [render for render, _ in members]
            masks += [mask for _, mask in members]
            out = sample(
                self.models,
                torch.from_numpy(preprocess.to_model_range(frames)),
                torch.from_numpy(np.stack(masks)[:, None].astype(np.float32)),
                len(references),
                prompt=request.parameters.prompt,
                steps=steps,
                guidance_scale=guidance,
                generator=generator,
                settings=settings,
            )
            completed = (out.permute(0, 2, 3, 1).cpu().numpy() * 255.0).round().astype(np.uint8)
            completed = completed[1:] if carried is not None else completed
            for index, image in zip(group, completed):
                generated[index] = image
            if settings.carry_last_completion:
                carried = (generated[group[-1]], squares[group[-1]][1])
        return [
            preprocess.completion_to_target(generated[i], render, seen)
            for i, (render, seen) in enumerate(zip(images.targets, images.seen))
        ]
