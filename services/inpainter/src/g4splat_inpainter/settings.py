"""Settings of an inpaint worker, from the environment (prefix G4SPLAT_, as the reconstructor's)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from g4splat_shared.enums import InpainterBackend
from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from g4splat_inpainter.runtime import DTYPES, RuntimeOptions


class InpainterSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="G4SPLAT_", extra="ignore")

    artifact_root: Path = Field(Path("out/store"), description="The shared artifact store root.")
    redis_url: str = Field("redis://127.0.0.1:6379/0", description="The Celery broker.")
    weights_dir: Path | None = Field(None, description="Folder holding <backend>/ weight folders.")
    inpaint_device: str = Field("cpu", description="torch device of the models ('cuda' on a GPU node).")
    inpaint_dtype: str = Field(
        "auto", description=f"Model precision, one of {', '.join(DTYPES)} (auto: float16 on CUDA, float32 on CPU)."
    )
    inpaint_cpu_offload: bool = Field(
        False, description="Keep each sub-model on the CPU until it runs (fits big models on small GPUs, slower)."
    )
    inpaint_vae_slicing: bool = Field(False, description="Decode the VAE one image at a time.")
    inpaint_vae_tiling: bool = Field(False, description="Decode the VAE in tiles.")
    inpaint_memory_budget_gb: float | None = Field(
        None, gt=0, description="GPU memory one group of a request may take; larger requests are split. Unset: no split."
    )
    inpaint_backends: Annotated[list[InpainterBackend], NoDecode] = Field(
        default_factory=lambda: [InpainterBackend.OPENCV],
        description="Backends this worker serves (queues inpaint.<backend>); comma-separated in the env.",
    )
    visibility_timeout_s: int = Field(
        3600, gt=0, description="Broker re-delivery timeout of unacknowledged inpaint messages."
    )

    @field_validator("inpaint_backends", mode="before")
    @classmethod
    def _split_names(cls, value: object) -> object:
        if isinstance(value, str):
            return [name.strip() for name in value.split(",") if name.strip()]
        return value

    @field_validator("inpaint_dtype")
    @classmethod
    def _known_dtype(cls, value: str) -> str:
        if value not in DTYPES:
            raise ValueError(f"must be one of {', '.join(DTYPES)}")
        return value

    def runtime(self, device: str | None = None) -> RuntimeOptions:
        """The backends' runtime options, on `device` unless G4SPLAT_INPAINT_DEVICE names one
        (in-process inpainting follows the job's device by default)."""
        explicit = "inpaint_device" in self.model_fields_set
        return RuntimeOptions(
            device=self.inpaint_device if explicit or device is None else device,
            dtype=self.inpaint_dtype,
            cpu_offload=self.inpaint_cpu_offload,
            vae_slicing=self.inpaint_vae_slicing,
            vae_tiling=self.inpaint_vae_tiling,
            memory_budget_gb=self.inpaint_memory_budget_gb,
        )
