"""Renders of trained surfels as numpy arrays, for the stages that only look (no gradients)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from g4splat_shared.camera import Camera

if TYPE_CHECKING:
    from g4splat.render import RasterConfig
    from g4splat.render.surfel_model import SurfelModel


@dataclass(frozen=True)
class SurfelRender:
    """One view of the surfels.

    Attributes:
        rgb: [H, W, 3] float32 in [0, 1], composited over the background.
        alpha: [H, W] float32 accumulated opacity.
        depth_median: [H, W] float32 camera z where transmittance first drops to 0.5, 0 elsewhere.
        depth_expected: [H, W] float32 alpha-weighted mean camera z (normalised by alpha).
        normals_world: [H, W, 3] float32 alpha-weighted surfel normals in the world frame, facing
            the camera, not normalised (0 where nothing renders).
    """

    rgb: np.ndarray
    alpha: np.ndarray
    depth_median: np.ndarray
    depth_expected: np.ndarray
    normals_world: np.ndarray


def torch_device(backend: str, device: str) -> str:
    """The device surfels must sit on for `backend`: only gsplat runs on the GPU."""
    return device if backend == "gsplat" else "cpu"


def render_surfels(
    model: SurfelModel,
    camera: Camera,
    *,
    backend: str = "cpu",
    raster: RasterConfig | None = None,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
    device: str = "cpu",
) -> SurfelRender:
    """Rasterize `model` at `camera` without autograd.

    Args:
        model: trained surfels (moved to `device` for the call).
        camera: pinhole view; the render has its size.
        backend: `g4splat.render.RasterBackend` value.
        raster: thresholds of the rasterizer (default `RasterConfig()`).
        background: RGB in [0, 1] behind the surfels.
        device: torch device (ignored, CPU, unless the backend is gsplat).
    """
    import torch

    device = torch_device(backend, device)
    from g4splat.render import rasterize_surfels

    with torch.no_grad():
        model = model.to(device)
        out = rasterize_surfels(
            means=model.means,
            quats=model.quats,
            scales=model.scales,
            opacities=model.opacities,
            colors=model.sh,
            world_to_camera=torch.as_tensor(camera.world_to_camera, dtype=torch.float32, device=device),
            K=torch.as_tensor(camera.K, dtype=torch.float32, device=device),
            width=camera.width,
            height=camera.height,
            background=torch.as_tensor(background, dtype=torch.float32, device=device),
            sh_degree=model.active_sh_degree,
            backend=backend,
            config=raster,
        )

        def array(t: torch.Tensor) -> np.ndarray:
            return t.detach().float().cpu().numpy()

        return SurfelRender(
            rgb=np.clip(array(out.rgb), 0.0, 1.0),
            alpha=array(out.alpha)[..., 0],
            depth_median=array(out.depth_median)[..., 0],
            depth_expected=array(out.depth_expected)[..., 0],
            normals_world=array(out.normals_world),
        )
