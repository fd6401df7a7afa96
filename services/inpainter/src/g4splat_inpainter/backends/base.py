"""The backend interface: load once per process, then complete targets request by request."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintImages, InpaintRequest

from g4splat_inpainter.runtime import RuntimeOptions


class BackendUnavailable(Exception):
    """The backend cannot run here (missing weights, missing library); the message says why."""

    code = "backend_unavailable"


class InpaintBackend(Protocol):
    """A model that completes the unseen pixels of target views.

    `load` runs once per worker process (it may take minutes for a diffusion model) with the
    folder holding one ``<backend>/`` weights folder per backend; `inpaint` must return one
    [H, W, 3] uint8 image per target, of the target's size, and should leave seen pixels as
    they were.
    """

    name: InpainterBackend

    def load(self, weights_dir: Path | None, runtime: RuntimeOptions) -> None: ...

    def inpaint(self, request: InpaintRequest, images: InpaintImages) -> list[np.ndarray]: ...


def checked_weights_folder(
    backend: InpainterBackend, weights_dir: Path | None, check: Callable[[Path], list[str]]
) -> Path:
    """`weights_dir/<backend>`, validated by `check`.

    Raises:
        BackendUnavailable: no weights folder configured, the backend's folder is missing, or
            `check` found problems (all of them are in the message).
    """
    name = backend.value
    if weights_dir is None:
        raise BackendUnavailable(
            f"inpainter {name!r} needs its weights but no weights folder is configured (set "
            f"G4SPLAT_WEIGHTS_DIR or --weights-dir to a folder holding {name}/); use --inpainter opencv instead"
        )
    folder = Path(weights_dir) / name
    if not folder.is_dir():
        raise BackendUnavailable(
            f"inpainter {name!r} needs its weights in {folder}, which does not exist (see `g4splat weights "
            f"check --backend {name}`); use --inpainter opencv instead"
        )
    problems = check(folder)
    if problems:
        listed = "\n  ".join(problems)
        raise BackendUnavailable(f"inpainter {name!r}: the weights in {folder} are not usable:\n  {listed}")
    return folder
