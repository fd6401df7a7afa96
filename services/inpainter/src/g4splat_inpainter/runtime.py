"""How a backend runs on this machine: device, precision, offload, memory, seed."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

DTYPES = ("auto", "float32", "float16", "bfloat16")


@dataclass(frozen=True)
class RuntimeOptions:
    """Attributes:
    device: torch device string ('cpu', 'cuda', 'cuda:1').
    dtype: weights and activations; 'auto' = float16 on CUDA, float32 on CPU.
    cpu_offload: keep the sub-models on the CPU and move each to the device only while it runs.
    vae_slicing: encode / decode one image at a time.
    vae_tiling: encode / decode in overlapping tiles (large images).
    memory_budget_gb: device memory a request may use; None = no limit.
    seed: default seed of the generators.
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

    def torch_dtype(self) -> Any:
        import torch

        if self.dtype == "auto":
            return torch.float16 if self.device.startswith("cuda") else torch.float32
        return getattr(torch, self.dtype)

    def generator(self, seed: int | None = None) -> Any:
        import torch

        return torch.Generator(device=self.device).manual_seed(self.seed if seed is None else seed)
