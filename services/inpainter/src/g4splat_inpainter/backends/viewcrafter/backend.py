"""The ViewCrafter inpainting backend: requests in, completed targets out.

Each request's targets are ordered along a camera path and cut into clips of `frames - 1`
(see `video`); every clip opens with the nearest photo and is denoised in one model run. The
generated frames are resized back to each target and its seen pixels are kept.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np
import torch
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest

from g4splat_inpainter.backends.base import BackendUnavailable, checked_weights_folder
from g4splat_inpainter.backends.tiny_tokenizer import write_tokenizer
from g4splat_inpainter.backends.viewcrafter.config import ViewCrafterConfig, preset, read_config
from g4splat_inpainter.backends.viewcrafter.model import ViewCrafterModel, init_random
from g4splat_inpainter.backends.viewcrafter.schedule import schedule_buffers
from g4splat_inpainter.backends.viewcrafter.tokenizer import TOKENIZER_DIR, PromptTokenizer
from g4splat_inpainter.backends.viewcrafter.video import clip_frames, plan_clips, to_target
from g4splat_inpainter.backends.viewcrafter.weights import check_weights, checkpoint_file, read_state_dict
from g4splat_inpainter.runtime import RuntimeOptions

log = logging.getLogger(__name__)


class Backend:
    """ViewCrafter behind `InpaintBackend`; `load` once, then `inpaint` per request."""

    name = InpainterBackend.VIEWCRAFTER

    def __init__(self) -> None:
        self.model: ViewCrafterModel | None = None
        self.tokenizer: PromptTokenizer | None = None
        self.runtime = RuntimeOptions()
        self._text_cache: dict[str, torch.Tensor] = {}

    @property
    def config(self) -> ViewCrafterConfig:
        if self.model is None:
            raise BackendUnavailable("inpainter 'viewcrafter' was never loaded")
        return self.model.config

    def load(self, weights_dir: Path | None, runtime: RuntimeOptions) -> None:
        """Read `<weights_dir>/viewcrafter/` strictly and place the model as `runtime` says.

        Raises:
            BackendUnavailable: no folder, or `check_weights` found problems (all listed).
        """
        folder = checked_weights_folder(self.name, weights_dir, check_weights)
        config = read_config(folder)
        path = checkpoint_file(folder, config)
        with torch.device("meta"):
            model = ViewCrafterModel(config)
        # Memory-mapped only when the weights are copied to a GPU: kept on the CPU they would
        # read the file for the worker's lifetime.
        mmap = runtime.on_cuda and not runtime.cpu_offload
        model.load_state_dict(read_state_dict(path, mmap=mmap), strict=True, assign=True)
        self._install(model, PromptTokenizer(folder / TOKENIZER_DIR), runtime)
        log.info("viewcrafter %s loaded from %s on %s", config.variant, path, runtime.device)

    @classmethod
    def from_random(cls, size: str, runtime: RuntimeOptions, seed: int = 0) -> Backend:
        """A loaded backend with seeded random weights: `size` 'tiny', 'full' (ViewCrafter_25)
        or a variant name; its tokenizer knows only the byte-level tokens."""
        config = preset(size)
        backend = cls()
        with torch.device("meta"):
            model = ViewCrafterModel(config)
        model.to_empty(device="cpu")
        for name, value in schedule_buffers(config.schedule).items():
            getattr(model, name).copy_(value)
        init_random(model, seed)
        with tempfile.TemporaryDirectory() as folder:
            write_tokenizer(Path(folder))
            tokenizer = PromptTokenizer(Path(folder))
        backend._install(model, tokenizer, runtime)
        return backend

    def _install(self, model: ViewCrafterModel, tokenizer: PromptTokenizer, runtime: RuntimeOptions) -> None:
        if runtime.vae_tiling or runtime.memory_budget_gb is not None:
            # Each clip is one forward of fixed size and the VAE already runs frame by frame.
            log.info("viewcrafter: vae_tiling and memory_budget_gb do not apply (one fixed-size clip per forward)")
        self.model = model.eval().to_runtime(runtime.device, runtime.torch_dtype(), offload=runtime.cpu_offload)
        self.tokenizer = tokenizer
        self.runtime = runtime
        self._text_cache = {}

    def _text_context(self, prompt: str) -> torch.Tensor:
        """[1, 77, context_dim] for `prompt`, computed once per prompt."""
        if prompt not in self._text_cache:
            model = self.model
            tokens = self.tokenizer([prompt]).to(model.execution_device)
            with torch.no_grad(), model.running(model.cond_stage_model):
                self._text_cache[prompt] = model.cond_stage_model(tokens)
        return self._text_cache[prompt]

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]:
        """One completed [H, W, 3] uint8 image per target, in the request's order."""
        config = self.config
        clips = plan_clips(
            [v.camera.to_camera() for v in request.references],
            [v.camera.to_camera() for v in request.targets],
            config.frames,
        )
        prompt = request.parameters.prompt or config.sampling.prompt
        text, uncond = self._text_context(prompt), self._text_context("")
        generator = self.runtime.generator(request.seed)
        completed: list[np.ndarray | None] = [None] * len(request.targets)
        for number, clip in enumerate(clips):
            frames = clip_frames(clip, images.references, images.targets, images.seen, config.frames, (config.height, config.width))
            video = torch.from_numpy(frames).permute(3, 0, 1, 2)[None]
            out = self.model.sample(
                video,
                text,
                uncond,
                steps=request.parameters.num_inference_steps or config.sampling.steps,
                guidance_scale=_or(request.parameters.guidance_scale, config.sampling.guidance_scale),
                generator=generator,
            )
            generated = out[0].permute(1, 2, 3, 0).cpu().numpy()
            for position, target in enumerate(clip.targets, start=1):
                completed[target] = to_target(generated[position], images.targets[target], images.seen[target])
            log.info("viewcrafter request %s: clip %d/%d done", request.request_id, number + 1, len(clips))
        return [image for image in completed if image is not None]


def _or(value: float | None, default: float) -> float:
    return default if value is None else value
