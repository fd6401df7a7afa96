"""Service settings (API and workers), from `G4SPLAT_*` environment variables.

`G4SPLAT_API_KEYS` lists the accepted bearer keys as their SHA-256 hashes with an owner name,
either as JSON (`[{"owner": "alice", "sha256": "<64 hex>"}]`) or compactly
(`alice:<64 hex>,bob:<64 hex>`); `hash_api_key` computes the hash. Without keys the API
accepts anonymous requests as owner `local`, so the settings refuse a non-loopback bind host
in that case.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
from enum import Enum
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any

from g4splat_shared.enums import Method, Preset
from g4splat_shared.input_policy import InputLimits
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

LOCAL_OWNER = "local"


class InpaintTransportKind(str, Enum):
    """How the reconstruct worker sends inpaint requests."""

    QUEUE = "queue"
    IN_PROCESS = "in_process"

_MIB = 1 << 20


def hash_api_key(key: str) -> str:
    """The SHA-256 hex digest under which a bearer key is configured."""
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


def is_loopback_host(host: str) -> bool:
    """Whether binding `host` keeps the server reachable from this machine only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class ApiKey(BaseModel):
    """One accepted bearer key, stored as its hash, and who it belongs to."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    owner: str = Field(
        pattern=r"^[A-Za-z0-9_.@-]{1,64}$",
        description="Owner name; jobs belong to owners, so several keys of one owner share jobs.",
    )
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="SHA-256 hex digest of the key (hash_api_key).")

    @field_validator("sha256", mode="before")
    @classmethod
    def _lowercase(cls, value: Any) -> Any:
        return value.strip().lower() if isinstance(value, str) else value


class Settings(BaseSettings):
    """Everything the API and the workers read from the environment."""

    model_config = SettingsConfigDict(env_prefix="G4SPLAT_", extra="ignore", frozen=True)

    artifact_root: Path = Field(
        Path("var/g4splat"), description="Root folder of the artifact store (job records, inputs, outputs)."
    )
    redis_url: str = Field("redis://127.0.0.1:6379/0", description="Redis: Celery broker and live progress events.")
    redis_timeout_s: float = Field(2.0, gt=0, description="Socket timeout of API calls to Redis, seconds.")
    api_keys: Annotated[list[ApiKey], NoDecode] = Field(
        default_factory=list, description="Accepted bearer keys (hashes) with their owners; empty: loopback only."
    )
    host: str = Field("127.0.0.1", description="Address `g4splat serve` binds.")
    port: int = Field(8000, ge=1, le=65535, description="Port `g4splat serve` binds.")

    max_file_bytes: int = Field(200 * _MIB, gt=0, description="Largest single uploaded file (or zip entry), bytes.")
    max_total_bytes: int = Field(2048 * _MIB, gt=0, description="Largest upload in all (and largest unzipped scene), bytes.")
    max_files: int = Field(500, gt=0, description="Most files in one upload (or entries in one zip).")
    max_image_pixels: int = Field(50_000_000, gt=0, description="Most pixels (width x height) of one image or video frame.")
    max_zip_ratio: float = Field(
        200.0, gt=1, description="Largest uncompressed/compressed size ratio of a zip entry; above it looks like a zip bomb."
    )
    default_method: Method = Field(Method.G4SPLAT, description="Method of a job that names none.")
    default_preset: Preset = Field(
        Preset.CPU, description="Preset of a job that names none ('cpu' suits CPU workers, 'paper' GPU ones)."
    )
    events_block_ms: int = Field(1000, gt=0, description="How long one events-stream read waits on Redis, ms.")
    events_poll_s: float = Field(
        1.0, gt=0, description="How often the events stream re-reads the job record (always, and instead of Redis when it is down)."
    )
    events_keepalive_s: float = Field(15.0, gt=0, description="Idle time after which the events stream sends a comment line.")

    weights_dir: Path = Field(Path("weights"), description="Folder of model weights (depth, inpainting).")
    visibility_timeout_s: int = Field(
        12 * 3600,
        gt=0,
        description="Celery/Redis visibility timeout: an unacknowledged task is redelivered after it, so it must "
        "exceed the longest job.",
    )
    lease_ttl_s: float = Field(120.0, gt=0, description="How long a worker's job lease lasts without renewal, seconds.")
    max_attempts: int = Field(3, ge=1, description="Attempts a job gets before it is failed for good.")
    worker_threads: int | None = Field(
        None,
        ge=1,
        description="CPU threads per job of a reconstruct worker (its --threads wins); unset: usable cores // "
        "concurrency.",
    )
    def upload_limits(self) -> InputLimits:
        """The input policy's limits of the API's uploads, which a served job's ingest keeps too."""
        return InputLimits(
            max_files=self.max_files,
            max_file_bytes=self.max_file_bytes,
            max_total_bytes=self.max_total_bytes,
            max_image_pixels=self.max_image_pixels,
            max_zip_ratio=self.max_zip_ratio,
        )

    def configured_weights_dir(self) -> Path | None:
        """`weights_dir` when the operator set it (`G4SPLAT_WEIGHTS_DIR`, or an argument), else
        None: the stages then run their weight-free methods and say so. The one place the
        weights folder of a job comes from (`g4splat run`, the workers, `g4splat eval`)."""
        return self.weights_dir if "weights_dir" in self.model_fields_set else None

    reconcile_interval_s: float = Field(
        30.0, gt=0, description="How often the reconciler re-enqueues queued jobs and fails abandoned ones, seconds."
    )
    reconcile_grace_s: float = Field(
        30.0,
        ge=0,
        description="A queued job with no message known to the broker is re-enqueued once it is this old, seconds "
        "(leaves the API time to enqueue after writing the record).",
    )
    inpaint_transport: InpaintTransportKind = Field(
        InpaintTransportKind.QUEUE,
        description="How the reconstruct worker reaches the inpainter: 'queue' (inpaint workers) or 'in_process'.",
    )
    inpaint_timeout_s: float = Field(
        1800.0, gt=0, description="How long a job waits for an inpaint worker to answer one request, seconds."
    )

    @field_validator("api_keys", mode="before")
    @classmethod
    def _parse_keys(cls, value: Any) -> Any:
        if not isinstance(value, str):
            return value
        text = value.strip()
        if not text:
            return []
        if text.startswith("["):
            return json.loads(text)
        keys = []
        for item in text.split(","):
            owner, sep, digest = item.strip().partition(":")
            if not sep:
                raise ValueError("G4SPLAT_API_KEYS entries must read owner:sha256hex")
            keys.append({"owner": owner, "sha256": digest})
        return keys

    @model_validator(mode="after")
    def _refuse_open_bind(self) -> Settings:
        if not self.api_keys and not is_loopback_host(self.host):
            raise ValueError(
                f"refusing to serve on {self.host} without API keys: set G4SPLAT_API_KEYS "
                "(owner:sha256 of each key) or bind 127.0.0.1"
            )
        return self

    def owner_for_digest(self, digest: str) -> str | None:
        """The owner of the key with this SHA-256, compared in constant time against every key."""
        found = None
        for key in self.api_keys:
            if hmac.compare_digest(key.sha256.encode(), digest.encode()):
                found = key.owner
        return found


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings, read once from the environment."""
    return Settings()
