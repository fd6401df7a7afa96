"""The SEVA network's shape and its sampling settings, with the published values as defaults.

Stable Virtual Camera (Zhou et al., 2025, "Stable Virtual Camera: Generative View Synthesis
with Diffusion Models"): an SD-2.1-shaped UNet whose attention layers mix all T frames, fed
with Plücker rays of every frame, the clean latents of the input frames and the mean CLIP
image embedding of the inputs; EDM-style discrete denoiser, Euler sampler.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

UNET_CONFIG_FILE = "unet_config.json"
"""Optional file beside `model.safetensors` giving a `SevaUNetConfig`; absent = the published
architecture. Only tiny random test models need it."""


@dataclass(frozen=True)
class SevaUNetConfig:
    """The UNet's architecture; defaults are the published 1.3B model (v1.0 and v1.1 alike).

    Attributes:
        in_channels: 4 noisy-latent + 1 input-frame mask + 6 Plücker channels.
        model_channels: width of the first level.
        out_channels: the latent's channels.
        num_frames: T, frames per forward the model was trained with.
        num_res_blocks: residual blocks per level.
        attention_resolutions: downsampling factors whose blocks carry a multi-view transformer.
        channel_mult: width multiplier per level.
        num_head_channels: channels per attention head.
        transformer_depth: transformer blocks per level.
        context_dim: the CLIP image embedding's size (cross-attention context).
        dense_in_channels: Plücker channels that modulate every residual block.
        unflatten_names: transformers whose spatial attention runs over all T frames' tokens at
            once (the others attend within each frame and mix frames in their time blocks).
    """

    in_channels: int = 11
    model_channels: int = 320
    out_channels: int = 4
    num_frames: int = 21
    num_res_blocks: int = 2
    attention_resolutions: tuple[int, ...] = (4, 2, 1)
    channel_mult: tuple[int, ...] = (1, 2, 4, 4)
    num_head_channels: int = 64
    transformer_depth: tuple[int, ...] = (1, 1, 1, 1)
    context_dim: int = 1024
    dense_in_channels: int = 6
    unflatten_names: tuple[str, ...] = ("middle_ds8", "output_ds4", "output_ds2")

    def __post_init__(self) -> None:
        if len(self.channel_mult) != len(self.transformer_depth):
            raise ValueError("channel_mult and transformer_depth need one entry per level")

    @classmethod
    def tiny(cls) -> SevaUNetConfig:
        """A two-level model of a few hundred thousand parameters with every kind of block:
        per-frame and all-frame spatial attention, time mixing, up and down sampling."""
        return cls(
            model_channels=32,
            num_res_blocks=1,
            attention_resolutions=(1, 2),
            channel_mult=(1, 2),
            num_head_channels=16,
            transformer_depth=(1, 1),
            context_dim=32,
            unflatten_names=("middle_ds2", "output_ds2"),
        )

    def save(self, folder: Path) -> None:
        (Path(folder) / UNET_CONFIG_FILE).write_text(json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def for_folder(cls, folder: Path) -> SevaUNetConfig:
        """The folder's `unet_config.json`, else the published architecture.

        Raises:
            ValueError: the file exists but is not a valid config.
        """
        path = Path(folder) / UNET_CONFIG_FILE
        if not path.is_file():
            return cls()
        try:
            raw = json.loads(path.read_text())
            known = {f.name for f in fields(cls)}
            unknown = sorted(set(raw) - known)
            if unknown:
                raise ValueError(f"unknown fields {unknown}")
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: not a SEVA UNet config ({exc})") from exc


@dataclass(frozen=True)
class SevaSampling:
    """How SEVA samples; defaults are the reference demo's (`demo.py`, `docs/CLI_USAGE.md`).

    Attributes:
        frames_per_forward: T frames in one forward (the model's 21).
        steps: Euler steps of a request that names none (the reference's 50).
        cfg: multi-view CFG scale of a one-pass request.
        cfg_two_pass: (anchors, the rest) scales of a request too large for one forward; the
            reference recommends 3.0 / 2.0 for sparse input views.
        cfg_min: the scale of frames that (nearly) coincide with an input frame.
        camera_scale: distance the first frame of a forward is put from the cameras' centre.
        max_short_side: working resolution's short side (the model's 576); smaller targets work
            at their own size, rounded down to a multiple of 64.
        max_references: input frames per forward at most (the nearest to the targets).
        log_snr_shift: the discretisation's log-SNR shift (sigmas times e^2.4).
        beta_start, beta_end: the DDPM betas' linear range in sqrt space.
        train_timesteps: the discrete denoiser's 1000 sigmas.
        size_multiple: working sizes are multiples of this (the latent halves three times).
    """

    frames_per_forward: int = 21
    steps: int = 50
    cfg: float = 2.0
    cfg_two_pass: tuple[float, float] = (3.0, 2.0)
    cfg_min: float = 1.2
    camera_scale: float = 2.0
    max_short_side: int = 576
    max_references: int = 10
    log_snr_shift: float = 2.4
    beta_start: float = 5e-6
    beta_end: float = 0.012
    train_timesteps: int = 1000
    size_multiple: int = 64
