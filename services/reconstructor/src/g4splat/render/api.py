"""`rasterize_surfels`: one call renders 2D Gaussian surfels into one view, on any backend."""

from __future__ import annotations

import torch
from torch import Tensor

from g4splat.geometry.depth import surface_normals, unproject_depth
from g4splat.render.compositing import Composited
from g4splat.render.output import RasterOutput
from g4splat.render.projection import project_surfels
from g4splat.render.raster_config import RasterBackend, RasterConfig
from g4splat.render.sh import MAX_SH_DEGREE, num_sh_bases, sh_to_rgb


def rasterize_surfels(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    opacities: Tensor,
    colors: Tensor,
    world_to_camera: Tensor,
    K: Tensor,
    width: int,
    height: int,
    background: Tensor | None = None,
    sh_degree: int | None = None,
    features: Tensor | None = None,
    near: float = 0.01,
    far: float = 1e10,
    backend: RasterBackend | str = RasterBackend.CPU,
    *,
    config: RasterConfig | None = None,
) -> RasterOutput:
    """Rasterize 2D Gaussian surfels (2DGS, Huang et al. SIGGRAPH 2024) into one pinhole view.

    The maths, shared by every backend, is in `semantics.md` beside this file.

    Args:
        means: [N, 3] world centres.
        quats: [N, 4] (w, x, y, z) rotations, need not be normalised.
        scales: [N, 2] activated (positive) scales along the two tangent axes, world units.
        opacities: [N] activated opacities in (0, 1).
        colors: [N, K, 3] SH coefficients with K >= (sh_degree + 1)^2 when `sh_degree` is set,
            else [N, 3] plain RGB.
        world_to_camera: [4, 4] rigid transform, OpenCV axes.
        K: [3, 3] intrinsics in pixels, pixel centres at integer coordinates.
        width, height: image size in pixels.
        background: [3] colour behind the surfels; default black.
        sh_degree: active SH degree (0..3), or None for plain RGB.
        features: [N, F] extra per-surfel channels composited like colour.
        near, far: surfels whose centre depth is outside (near, far) are culled.
        backend: 'cpu' (native C++), 'torch' (reference) or 'gsplat' (CUDA tensors only).
        config: thresholds and tiling; `RasterConfig()` (the 2DGS values) by default. Its
            `backend` field is not consulted: `backend` decides.
    Returns:
        RasterOutput; every image is differentiable w.r.t. means, quats, scales, opacities,
        colors and features.
    Raises:
        ValueError: shapes or devices that do not fit.
        g4splat.render.cpu_backend.CpuBackendUnavailable: the native extension cannot be built.
    """
    backend = RasterBackend(backend)
    config = config or RasterConfig()
    _check_inputs(means, quats, scales, opacities, colors, world_to_camera, K, width, height, sh_degree, features)
    dtype, device = means.dtype, means.device
    world_to_camera = world_to_camera.to(dtype=dtype, device=device)
    K = K.to(dtype=dtype, device=device)
    if background is None:
        background = torch.zeros(3, dtype=dtype, device=device)
    background = background.to(dtype=dtype, device=device)

    rgb = _surfel_rgb(means, colors, world_to_camera, sh_degree)
    if backend is RasterBackend.GSPLAT:
        from g4splat.render.gsplat_backend import rasterize_gsplat

        return rasterize_gsplat(
            means, quats, scales, opacities, rgb, world_to_camera, K, width, height,
            background, features, near, far, config,
        )  # fmt: skip
    if device.type != "cpu":
        raise ValueError(f"backend '{backend.value}' runs on CPU tensors; got {device} (use backend='gsplat')")

    screen_offset = torch.zeros_like(means[:, :2]).requires_grad_() if torch.is_grad_enabled() else None
    if backend is RasterBackend.CPU:
        from g4splat.render.cpu_backend import project_surfels_cpu

        projected = project_surfels_cpu(
            means, quats, scales, opacities, world_to_camera, K, width, height,
            near=near, far=far, config=config, screen_offset=screen_offset,
        )  # fmt: skip
    else:
        projected = project_surfels(
            means, quats, scales, opacities, world_to_camera, K, width, height,
            near=near, far=far, alpha_min=config.alpha_min, lowpass_radius_px=config.lowpass_radius_px,
            screen_offset=screen_offset,
        )  # fmt: skip
    parts = [rgb, projected.normals] + ([features.to(dtype)] if features is not None else [])
    channels = torch.cat(parts, dim=-1).to(dtype)
    composited = _composite(backend)(
        projected.means2d, projected.transforms, opacities.to(dtype), channels, projected.rects, projected.depths,
        width, height, config, near,
    )  # fmt: skip
    return _assemble(composited, background, world_to_camera, K, features is not None, config.depth_eps,
                     projected.radii, projected.means2d, screen_offset, (width, height))  # fmt: skip


def _composite(backend: RasterBackend):
    if backend is RasterBackend.TORCH:
        from g4splat.render.torch_backend import composite_torch

        return composite_torch
    from g4splat.render.cpu_backend import composite_cpu

    return composite_cpu


def _surfel_rgb(means: Tensor, colors: Tensor, world_to_camera: Tensor, sh_degree: int | None) -> Tensor:
    if sh_degree is None:
        return colors
    R_cw, t_cw = world_to_camera[:3, :3], world_to_camera[:3, 3]
    camera_centre = -(R_cw.T @ t_cw)
    return sh_to_rgb(colors, means - camera_centre, sh_degree)


def _assemble(
    composited: Composited,
    background: Tensor,
    world_to_camera: Tensor,
    K: Tensor,
    has_features: bool,
    depth_eps: float,
    radii: Tensor,
    means2d: Tensor,
    screen_offset: Tensor | None,
    image_size: tuple[int, int],
) -> RasterOutput:
    channels = composited.channels
    alpha = composited.alpha
    normals_camera = channels[..., 3:6]
    depth_expected = composited.depth_sum / alpha.clamp_min(depth_eps)
    return RasterOutput(
        rgb=channels[..., :3] + (1.0 - alpha) * background,
        alpha=alpha,
        depth_expected=depth_expected,
        depth_median=composited.depth_median,
        normals_camera=normals_camera,
        # Row vectors: n_world = R_cw^T n_camera.
        normals_world=normals_camera @ world_to_camera[:3, :3],
        normals_from_depth=surface_normals(unproject_depth(depth_expected[..., 0], K)),
        distortion=composited.distortion,
        features=channels[..., 6:] if has_features else None,
        radii=radii,
        means2d=means2d,
        screen_offset=screen_offset,
        image_size=image_size,
    )


def _check_inputs(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    opacities: Tensor,
    colors: Tensor,
    world_to_camera: Tensor,
    K: Tensor,
    width: int,
    height: int,
    sh_degree: int | None,
    features: Tensor | None,
) -> None:
    n = means.shape[0] if means.dim() == 2 else -1
    expected = {
        "means": (means, (n, 3)),
        "quats": (quats, (n, 4)),
        "scales": (scales, (n, 2)),
        "opacities": (opacities, (n,)),
        "world_to_camera": (world_to_camera, (4, 4)),
        "K": (K, (3, 3)),
    }
    for name, (tensor, shape) in expected.items():
        if tuple(tensor.shape) != shape:
            raise ValueError(f"{name} must have shape {list(shape)} (N = {n}), got {list(tensor.shape)}")
    if sh_degree is None:
        if tuple(colors.shape) != (n, 3):
            raise ValueError(f"colors must be [N, 3] RGB without sh_degree, got {list(colors.shape)}")
    else:
        if not 0 <= sh_degree <= MAX_SH_DEGREE:
            raise ValueError(f"sh_degree must be in 0..{MAX_SH_DEGREE}, got {sh_degree}")
        k = num_sh_bases(sh_degree)
        if colors.dim() != 3 or colors.shape[0] != n or colors.shape[1] < k or colors.shape[2] != 3:
            raise ValueError(f"colors must be [N, >={k}, 3] SH coefficients for degree {sh_degree}, got {list(colors.shape)}")
    if features is not None and (features.dim() != 2 or features.shape[0] != n):
        raise ValueError(f"features must be [N, F], got {list(features.shape)}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    for name, tensor in (("quats", quats), ("scales", scales), ("opacities", opacities), ("colors", colors)):
        if tensor.device != means.device:
            raise ValueError(f"{name} is on {tensor.device}, means on {means.device}")
