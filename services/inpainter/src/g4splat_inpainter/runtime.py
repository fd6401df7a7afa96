"""How a diffusion backend runs on this machine: device, precision, memory savers, seed.

Importing this module loads no torch: `torch_dtype` and `generator` import it when called, so
the settings and the CLI stay light.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

DTYPES = ("auto", "float32", "float16", "bfloat16")


@dataclass(frozen=True)
class RuntimeOptions:
    """Where and how a backend's model runs.

    Attributes:
        device: torch device of the model ('cpu', 'cuda', 'cuda:1').
        dtype: weights and activations: 'auto' (float16 on CUDA, float32 elsewhere), 'float32',
            'float16' or 'bfloat16'.
        cpu_offload: keep each sub-model on the CPU until it runs (diffusers' model CPU
            offload): slower, but a large model fits a small GPU.
        vae_slicing: decode the VAE one image at a time (less peak memory for big batches).
        vae_tiling: decode the VAE in overlapping tiles (less peak memory for big images).
        memory_budget_gb: GPU memory a request may take; larger requests are split into groups
            that fit it. None: one group per request as the model's reference does.
        seed: the seed of models built with random weights (`Backend.from_random`); requests
            bring their own seed for the sampler's noise.
    """

    device: str = "cpu"
    dtype: str = "auto"
    cpu_offload: bool = False
    vae_slicing: bool = False
    vae_tiling: bool = False
    memory_budget_gb: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {', '.join(DTYPES)}, got {self.dtype!r}")
        if self.memory_budget_gb is not None and self.memory_budget_gb <= 0:
            raise ValueError(f"memory_budget_gb must be positive, got {self.memory_budget_gb}")

    @property
    def on_cuda(self) -> bool:
        return self.device.startswith("cuda")

    def torch_dtype(self) -> torch.dtype:
        """The torch dtype of `dtype` ('auto': float16 on CUDA, float32 elsewhere)."""
        import torch

        name = self.dtype
        if name == "auto":
            name = "float16" if self.on_cuda else "float32"
        return getattr(torch, name)

    def generator(self, seed: int | None = None) -> torch.Generator:
        """A CPU generator seeded with `seed` (default `self.seed`).

        Noise is drawn on the CPU and then moved, so a seed gives the same noise on every device
        (and with CPU offload, where the model's device changes between calls).
        """
        import torch

        return torch.Generator(device="cpu").manual_seed(self.seed if seed is None else int(seed))
