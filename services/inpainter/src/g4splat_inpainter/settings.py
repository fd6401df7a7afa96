"""Settings of an inpaint worker, from the environment (prefix G4SPLAT_, as the reconstructor's)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from g4splat_shared.enums import InpainterBackend
from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


class InpainterSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="G4SPLAT_", extra="ignore")

    artifact_root: Path = Field(Path("out/store"), description="The shared artifact store root.")
    redis_url: str = Field("redis://127.0.0.1:6379/0", description="The Celery broker.")
    weights_dir: Path | None = Field(None, description="Folder holding <backend>/ weight folders.")
    inpaint_device: str = Field("cpu", description="torch device of the models ('cuda' on a GPU node).")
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
