"""Surfel checkpoints: written to a temporary name and renamed, so a resumed job sees the whole
file or none."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch
from g4splat_shared.atomic import atomic_write_with

from g4splat.render.surfel_model import SurfelModel

CHECKPOINT_FORMAT = "g4splat-surfels/1"


def save_checkpoint(
    model: SurfelModel, path: str | os.PathLike[str], *, metadata: dict[str, Any] | None = None
) -> Path:
    """Write `model` (and JSON-like `metadata`, e.g. iterations and seed) to `path` atomically."""
    payload = {"format": CHECKPOINT_FORMAT, "model": model.to_state(), "metadata": dict(metadata or {})}
    return atomic_write_with(path, lambda tmp: torch.save(payload, tmp))


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[SurfelModel, dict[str, Any]]:
    """Read a checkpoint written by `save_checkpoint`: the model (on CPU) and its metadata.

    Raises:
        ValueError: the file is not a surfel checkpoint.
    """
    payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint")
    return SurfelModel.from_state(payload["model"]), payload["metadata"]
