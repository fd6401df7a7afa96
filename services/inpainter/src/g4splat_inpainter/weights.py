"""Weights folders of the diffusion backends: validate one, or write a tiny random one.

Each backend's package has a `weights` module with `check_weights(folder) -> list[str]` and
`write_tiny_weights(folder, seed)`; this module dispatches to it by backend name. A deployment
keeps one folder per backend under its weights folder: ``<weights_dir>/<backend>/``.
"""

from __future__ import annotations

from pathlib import Path

from g4splat_shared.atomic import FILE_MODE
from g4splat_shared.enums import InpainterBackend

from g4splat_inpainter.backends import DIFFUSION_PACKAGES, diffusion_module

WEIGHTED_BACKENDS: tuple[InpainterBackend, ...] = tuple(DIFFUSION_PACKAGES)


def backend_folder(path: Path, backend: InpainterBackend | str) -> Path:
    """The weights folder of `backend` that `path` names: ``path/<backend>`` when it exists
    (`path` is a deployment's weights folder), else `path` itself."""
    nested = Path(path) / InpainterBackend(backend).value
    return nested if nested.is_dir() else Path(path)


def check_weights(backend: InpainterBackend | str, folder: Path) -> list[str]:
    """Every problem of `folder` as `backend`'s weights (empty: it loads strictly).

    Raises:
        BackendUnavailable: the backend's package or a library it needs is missing.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return [f"{folder}: not a folder"]
    return list(diffusion_module(backend, "weights").check_weights(folder))


def write_tiny_weights(backend: InpainterBackend | str, folder: Path, seed: int = 0) -> Path:
    """Write a tiny random model of `backend` in its published layout into `folder`; returns it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    diffusion_module(backend, "weights").write_tiny_weights(folder, seed=seed)
    # safetensors writes its files 0600; weights are read by the workers, which may run as
    # another user (the images' g4splat), so they get the mode open() would have given them.
    for path in folder.rglob("*"):
        if path.is_file():
            path.chmod(FILE_MODE)
    return folder
