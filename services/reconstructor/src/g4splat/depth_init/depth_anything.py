"""Depth Anything V2 through Hugging Face transformers, from a local weights folder only.

The folder is what `DepthAnythingForDepthEstimation.save_pretrained` and the image processor's
`save_pretrained` write (config.json, model.safetensors, preprocessor_config.json). Nothing is
downloaded: loading runs with `local_files_only=True` and HF_HUB_OFFLINE=1.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from g4splat.depth_init.backend import DepthEstimate, DepthKind, DepthView, Progress, no_progress
from g4splat.depth_init.config import DepthAnythingSettings

WEIGHTS_SUBDIR = "depth_anything_v2"
"""Where the network's folder sits inside the weights folder."""


def weights_folder(weights_dir: Path | None) -> Path | None:
    """`<weights_dir>/depth_anything_v2` when it holds a model config, else None."""
    if weights_dir is None:
        return None
    folder = Path(weights_dir) / WEIGHTS_SUBDIR
    return folder if (folder / "config.json").is_file() else None


def network_input_size(width: int, height: int, settings: DepthAnythingSettings) -> tuple[int, int]:
    """(width, height) the network sees, as the original Depth Anything V2 `image2tensor` picks it.

    The image is scaled so that its shorter side becomes `input_size` (aspect kept), and each side
    is rounded to the nearest multiple of `multiple_of`, rounding up instead when rounding would
    fall below `input_size` (the reference `Resize` with resize_method='lower_bound').
    """
    scale = settings.input_size / min(width, height)
    m = settings.multiple_of

    def constrain(x: float) -> int:
        y = int(round(x / m) * m)
        if y < settings.input_size:
            y = int(math.ceil(x / m) * m)
        return y

    return constrain(width * scale), constrain(height * scale)


class DepthAnythingV2Backend:
    """Relative disparity from Depth Anything V2, one view at a time.

    The network's output is resized back to the image size (bilinear, as the reference
    `infer_image` does); confidence is 1 wherever the output is finite, since the network gives
    no per-pixel uncertainty.
    """

    name = "depth_anything_v2"

    def __init__(self, folder: Path, settings: DepthAnythingSettings, device: str = "cpu") -> None:
        os.environ.setdefault("HF_HUB_OFFLINE", "1")
        try:
            from transformers import AutoImageProcessor, DepthAnythingForDepthEstimation
            from transformers.utils import logging as hf_logging
        except ImportError as exc:
            raise ImportError(
                "Depth Anything V2 needs transformers: pip install 'g4splat-reconstructor[models]'"
            ) from exc
        hf_logging.disable_progress_bar()
        self.settings = settings
        self.device = device
        self.processor = AutoImageProcessor.from_pretrained(str(folder), local_files_only=True)
        self.model = DepthAnythingForDepthEstimation.from_pretrained(str(folder), local_files_only=True)
        self.model.to(device).eval()

    def estimate(self, image: np.ndarray) -> DepthEstimate:
        """Disparity of one image.

        Args:
            image: [H, W, 3] uint8 RGB.
        Returns:
            [H, W] disparity (relative: unknown scale and shift), kind DISPARITY.
        """
        import torch
        import torch.nn.functional as F

        height, width = image.shape[:2]
        net_w, net_h = network_input_size(width, height, self.settings)
        inputs = self.processor(
            images=image,
            return_tensors="pt",
            size={"height": net_h, "width": net_w},
            keep_aspect_ratio=False,
            ensure_multiple_of=1,
        )
        with torch.no_grad():
            predicted = self.model(pixel_values=inputs["pixel_values"].to(self.device)).predicted_depth
            disparity = F.interpolate(
                predicted[:, None].float(), size=(height, width), mode="bilinear", align_corners=False
            )
        values = disparity[0, 0].cpu().numpy().astype(np.float32)
        return DepthEstimate(values=values, kind=DepthKind.DISPARITY, confidence=np.isfinite(values).astype(np.float32))

    def estimate_views(self, views: Sequence[DepthView], progress: Progress = no_progress) -> list[DepthEstimate]:
        estimates = []
        for i, view in enumerate(views):
            progress(i / len(views), f"depth anything v2: {view.camera.name}")
            estimates.append(self.estimate(view.image))
        return estimates
