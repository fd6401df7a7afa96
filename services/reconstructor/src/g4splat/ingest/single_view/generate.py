"""Asking the diffusion backend for the views around the photo, through the inpaint client the
generative loop uses (in-process for `g4splat run`, the inpaint queue in the service)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import InpaintParameters

from g4splat.core.errors import UserError
from g4splat.job.inpaint import Inpainter, InpaintFailed, InpaintTarget, InpaintTimeout, InpaintView

SINGLE_VIEW_BACKENDS = (InpainterBackend.SEVA, InpainterBackend.SEE3D)
"""Backends that generate views from a photo and cameras alone (See3D with its `single` UNet)."""


def require_single_view_backend(backend: InpainterBackend) -> None:
    """Raises:
    UserError (code single_view_needs_diffusion): `backend` cannot generate views of one photo.
    """
    if InpainterBackend(backend) not in SINGLE_VIEW_BACKENDS:
        names = " or ".join(b.value for b in SINGLE_VIEW_BACKENDS)
        raise UserError(
            f"a single photo needs a diffusion inpainter to generate the views around it; inpainter "
            f"{InpainterBackend(backend).value!r} cannot: use --inpainter {names} with its weights "
            "(--weights-dir or G4SPLAT_WEIGHTS_DIR; see `g4splat weights`), or give several photos",
            code="single_view_needs_diffusion",
        )


def generate_surrounding_views(
    photo: np.ndarray,
    camera: Camera,
    targets: Sequence[Camera],
    backend: InpainterBackend,
    seed: int,
    steps: int,
    inpainter: Inpainter,
) -> list[np.ndarray]:
    """The views `backend` generates at `targets` from `photo` [H, W, 3] uint8 seen by `camera`.

    Every target goes as a render with nothing seen, so the backend invents all of it; the
    request goes through `inpainter` (the job's inpaint client).

    Returns:
        One [H_t, W_t, 3] uint8 image per target.
    Raises:
        UserError: the backend is not one of `SINGLE_VIEW_BACKENDS`, cannot load (its weights are
            missing or wrong: the message says which), failed, or no worker answered.
    """
    require_single_view_backend(backend)
    blank = [
        InpaintTarget(
            image=np.zeros((t.height, t.width, 3), np.uint8), seen=np.zeros((t.height, t.width), bool), camera=t
        )
        for t in targets
    ]
    try:
        output = inpainter.inpaint(
            backend,
            seed,
            blank,
            [InpaintView(image=photo, camera=camera)],
            InpaintParameters(num_inference_steps=steps),
        )
    except (InpaintFailed, InpaintTimeout) as exc:
        raise UserError(
            f"generating the views around the photo with {InpainterBackend(backend).value} failed: {exc}",
            code=getattr(exc, "code", "inpaint_failed"),
        ) from exc
    return list(output.images)
