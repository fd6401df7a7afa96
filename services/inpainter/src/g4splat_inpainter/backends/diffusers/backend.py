"""The generic diffusers inpainting backend: `AutoPipelineForInpainting` on each target alone.

Each render is scaled so that its long side is the pipeline's native resolution (the UNet's
sample size times the VAE's factor: 512 for SD-2 inpainting, 1024 for SDXL), rounded to
multiples of 8, completed, scaled back and composited with its seen pixels. Mask polarity is
converted here: our masks are 255 where the render is kept, diffusers repaints where white.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest
from PIL import Image

from g4splat_inpainter.backends.base import BackendUnavailable, checked_weights_folder
from g4splat_inpainter.backends.diffusers.weights import check_weights, tiny_pipeline, uses_fp16_variant
from g4splat_inpainter.backends.quiet import quiet_loading
from g4splat_inpainter.runtime import RuntimeOptions

DEFAULT_STEPS = 50
DEFAULT_GUIDANCE = 7.5


def repaint_mask(seen: np.ndarray) -> Image.Image:
    """diffusers' mask of a target: white (255) where it must be painted, i.e. where unseen."""
    return Image.fromarray(np.where(seen, 0, 255).astype(np.uint8), mode="L")


def working_size(width: int, height: int, native: int) -> tuple[int, int]:
    """(w, h) with the long side `native`, the aspect kept, both multiples of 8."""
    scale = native / max(width, height)
    return max(8, round(width * scale / 8) * 8), max(8, round(height * scale / 8) * 8)


class Backend:
    name = InpainterBackend.DIFFUSERS

    def __init__(self) -> None:
        self.pipe = None
        self.runtime = RuntimeOptions()

    def load(self, weights_dir: Path | None, runtime: RuntimeOptions) -> None:
        from diffusers import AutoPipelineForInpainting

        folder = checked_weights_folder(self.name, weights_dir, check_weights)
        variant = "fp16" if uses_fp16_variant(folder, "unet", "diffusers") else None
        try:
            with quiet_loading():
                pipe = AutoPipelineForInpainting.from_pretrained(folder, torch_dtype=runtime.torch_dtype(), variant=variant)
        except (ValueError, OSError, TypeError) as exc:
            raise BackendUnavailable(f"inpainter 'diffusers': {folder} is not an inpainting pipeline: {exc}") from exc
        self._place(pipe, runtime)

    @classmethod
    def from_random(cls, size: str, runtime: RuntimeOptions, seed: int = 0) -> Backend:
        """A loaded backend with random weights: 'tiny' (the tiny SD inpainting pipeline) or
        'full' (SD-2 inpainting's shapes: 865M UNet, 9 input channels)."""
        if size not in ("tiny", "full"):
            raise ValueError(f"size must be 'tiny' or 'full', got {size!r}")
        with quiet_loading():
            pipe = tiny_pipeline(seed) if size == "tiny" else _full_sd2_inpainting(seed)
        backend = cls()
        backend._place(pipe.to(dtype=runtime.torch_dtype()), runtime)
        return backend

    def _place(self, pipe, runtime: RuntimeOptions) -> None:
        if runtime.cpu_offload:
            if importlib.util.find_spec("accelerate") is None:
                raise BackendUnavailable("inpainter 'diffusers' with G4SPLAT_INPAINT_CPU_OFFLOAD needs accelerate: pip install accelerate")
            pipe.enable_model_cpu_offload(device=runtime.device)
        else:
            pipe.to(runtime.device)
        if runtime.vae_slicing:
            pipe.vae.enable_slicing()
        if runtime.vae_tiling:
            pipe.vae.enable_tiling()
        pipe.set_progress_bar_config(disable=True)
        self.pipe, self.runtime = pipe, runtime

    def native_resolution(self) -> int:
        if self.pipe is None:
            raise RuntimeError("diffusers backend used before load")
        return int(self.pipe.unet.config.sample_size) * int(self.pipe.vae_scale_factor)

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]:
        if self.pipe is None:
            raise RuntimeError("diffusers backend used before load")
        params = request.parameters
        steps = params.num_inference_steps or DEFAULT_STEPS
        guidance = DEFAULT_GUIDANCE if params.guidance_scale is None else params.guidance_scale
        generator = self.runtime.generator(request.seed)
        native = self.native_resolution()
        completed = []
        for render, seen in zip(images.targets, images.seen):
            if seen.all():
                completed.append(render.copy())
                continue
            height, width = render.shape[:2]
            size = working_size(width, height, native)
            result = self.pipe(
                prompt=params.prompt,
                image=Image.fromarray(render).resize(size, Image.Resampling.BICUBIC),
                mask_image=repaint_mask(seen).resize(size, Image.Resampling.NEAREST),
                width=size[0],
                height=size[1],
                num_inference_steps=steps,
                guidance_scale=guidance,
                strength=1.0,
                generator=generator,
                output_type="np",
            ).images[0]
            painted = Image.fromarray((np.clip(result, 0, 1) * 255).round().astype(np.uint8))
            back = np.asarray(painted.resize((width, height), Image.Resampling.BICUBIC))
            completed.append(np.where(seen[..., None], render, back))
        return completed


def _full_sd2_inpainting(seed: int):
    """SD-2 inpainting's architecture with random weights (its published configs)."""
    import tempfile

    import torch
    from diffusers import AutoencoderKL, DDIMScheduler, StableDiffusionInpaintPipeline, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    from g4splat_inpainter.backends.diffusers.weights import SCHEDULER
    from g4splat_inpainter.backends.see3d.weights import FULL_TEXT, FULL_VAE
    from g4splat_inpainter.backends.tiny_tokenizer import write_tokenizer

    torch.manual_seed(seed)
    unet = UNet2DConditionModel(
        sample_size=64, in_channels=9, out_channels=4, cross_attention_dim=1024, attention_head_dim=[5, 10, 20, 20],
        use_linear_projection=True,
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        write_tokenizer(Path(tmp))
        tokenizer = CLIPTokenizer.from_pretrained(tmp)
    return StableDiffusionInpaintPipeline(
        vae=AutoencoderKL.from_config({**FULL_VAE, "sample_size": 512}),
        text_encoder=CLIPTextModel(CLIPTextConfig(**FULL_TEXT)),
        tokenizer=tokenizer, unet=unet, scheduler=DDIMScheduler.from_config(SCHEDULER),
        safety_checker=None, feature_extractor=None, requires_safety_checker=False,
    )  # fmt: skip
