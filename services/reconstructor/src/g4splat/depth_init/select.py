"""Which depth backend runs: the configured one, or for AUTO the network when its weights exist."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from g4splat.depth_init.backend import DepthBackend
from g4splat.depth_init.config import DepthBackendKind, DepthInitConfig
from g4splat.depth_init.depth_anything import WEIGHTS_SUBDIR, weights_folder


class BackendUnavailable(Exception):
    """The requested backend cannot run here (e.g. its weights are missing)."""


@dataclass(frozen=True)
class ResolvedBackend:
    """The backend that runs, and a note when it is not the one asked for (None otherwise)."""

    backend: DepthBackend
    note: str | None


def configured_weights_dir(config: DepthInitConfig) -> Path | None:
    """`config.weights_dir` (the job fills it from `Settings.weights_dir`), else None."""
    return Path(config.weights_dir) if config.weights_dir is not None else None


def create_backend(kind: DepthBackendKind, config: DepthInitConfig, device: str = "cpu") -> DepthBackend:
    """The backend `kind` (not AUTO).

    Raises:
        BackendUnavailable: Depth Anything V2 without `<weights_dir>/depth_anything_v2/`.
    """
    kind = DepthBackendKind(kind)
    if kind is DepthBackendKind.MVS:
        from g4splat.depth_init.mvs import MvsBackend

        return MvsBackend(config.mvs)
    if kind is DepthBackendKind.DEPTH_ANYTHING_V2:
        weights = configured_weights_dir(config)
        folder = weights_folder(weights)
        if folder is None:
            where = f"{weights / WEIGHTS_SUBDIR}" if weights is not None else f"<weights_dir>/{WEIGHTS_SUBDIR}"
            raise BackendUnavailable(
                f"Depth Anything V2 weights not found at {where} (set depth_init.weights_dir or $G4SPLAT_WEIGHTS_DIR)"
            )
        from g4splat.depth_init.depth_anything import DepthAnythingV2Backend

        return DepthAnythingV2Backend(folder, config.depth_anything, device=device)
    raise ValueError(f"create_backend needs a concrete backend, got {kind.value}")


def resolve_backend(config: DepthInitConfig, device: str = "cpu") -> ResolvedBackend:
    """The backend of `config.backend`; AUTO takes Depth Anything V2 when its weights exist, else MVS.

    Raises:
        BackendUnavailable: an explicitly requested backend cannot run.
    """
    if config.backend is not DepthBackendKind.AUTO:
        return ResolvedBackend(create_backend(config.backend, config, device), None)
    try:
        return ResolvedBackend(create_backend(DepthBackendKind.DEPTH_ANYTHING_V2, config, device), None)
    except BackendUnavailable as exc:
        note = f"initial depth by plane-sweep stereo (mvs): {exc}"
        return ResolvedBackend(create_backend(DepthBackendKind.MVS, config, device), note)
