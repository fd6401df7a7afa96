"""CUDA backend: `gsplat.rasterization_2dgs` behind the `rasterize_surfels` contract.

gsplat is imported only here, and only for CUDA tensors. Its semantics differ from
`semantics.md` in the ways listed there (alpha clamp, centre depths, L1 distortion, median rule);
`scripts/gpu_check.py` measures the gap against the `cpu` backend.
"""

from __future__ import annotations

import torch
from torch import Tensor

from g4splat.geometry.depth import surface_normals, unproject_depth
from g4splat.render.output import RasterOutput
from g4splat.render.raster_config import RasterConfig

_INSTALL_HINT = "pip install 'g4splat-reconstructor[cuda]' (gsplat>=1.4, needs a CUDA toolkit)"


def has_gsplat() -> bool:
    """Whether gsplat imports and a CUDA device is present."""
    if not torch.cuda.is_available():
        return False
    try:
        import gsplat  # noqa: F401
    except ImportError:
        return False
    return True


def rasterize_gsplat(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    opacities: Tensor,
    rgb: Tensor,
    world_to_camera: Tensor,
    K: Tensor,
    width: int,
    height: int,
    background: Tensor,
    features: Tensor | None,
    near: float,
    far: float,
    config: RasterConfig,
) -> RasterOutput:
    """Render with gsplat; arguments as `rasterize_surfels` takes them after SH evaluation.

    Args:
        rgb: [N, 3] per-surfel colour (SH already evaluated, so all backends share the colours).
        background: [3].
        Others: as `rasterize_surfels`, all on one CUDA device.
    Raises:
        ValueError: tensors not on CUDA. ImportError: gsplat missing (with the install hint).
    """
    if means.device.type != "cuda":
        raise ValueError(f"backend 'gsplat' needs CUDA tensors, got {means.device}")
    try:
        from gsplat import rasterization_2dgs
    except ImportError as exc:
        raise ImportError(f"backend 'gsplat' needs the gsplat package: {_INSTALL_HINT}") from exc

    n = means.shape[0]
    channels = rgb if features is None else torch.cat([rgb, features.to(rgb.dtype)], dim=-1)
    # gsplat samples pixel (x, y) at (x + 0.5, y + 0.5); ours sits at (x, y).
    K_gsplat = K.clone()
    K_gsplat[0, 2] += 0.5
    K_gsplat[1, 2] += 0.5
    # gsplat takes [N, 3] scales and ignores the third for 2DGS.
    scales3 = torch.cat([scales, torch.ones_like(scales[:, :1])], dim=-1)
    colors, alphas, normals_world, _, distortion, median, meta = rasterization_2dgs(
        means,
        quats,
        scales3,
        opacities,
        channels,
        world_to_camera[None],
        K_gsplat[None],
        width,
        height,
        near_plane=near,
        far_plane=far,
        tile_size=config.tile_size,
        render_mode="RGB+D",
        distloss=True,
        packed=False,
    )
    colors, alpha = colors[0], alphas[0]
    depth_sum = colors[..., -1:]
    depth_expected = depth_sum / alpha.clamp_min(config.depth_eps)
    normals_world = normals_world[0]
    R_cw = world_to_camera[:3, :3]
    normals_camera = normals_world @ R_cw.T
    radii = meta["radii"][0]
    if radii.dim() == 2:
        radii = radii.max(dim=-1).values
    densify = meta.get("gradient_2dgs")
    return RasterOutput(
        rgb=colors[..., :3] + (1.0 - alpha) * background,
        alpha=alpha,
        depth_expected=depth_expected,
        depth_median=median[0],
        normals_camera=normals_camera,
        normals_world=normals_world,
        normals_from_depth=surface_normals(unproject_depth(depth_expected[..., 0], K)),
        distortion=distortion[0],
        features=colors[..., 3:-1] if features is not None else None,
        radii=radii.to(torch.int32).reshape(n),
        means2d=meta["means2d"][0] - 0.5,
        screen_offset=densify,
        image_size=(width, height),
    )
