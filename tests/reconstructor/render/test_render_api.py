"""The public entry point: validation, densification signal, config, light import."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch
from render_scenes import random_scene

from g4splat.config import resolve_config
from g4splat.render import RasterBackend, RasterConfig, ScreenGradScale, rasterize_surfels
from g4splat.render.projection import project_surfels
from g4splat.render.torch_backend import composite_torch


def test_importing_the_package_and_its_config_loads_no_torch():
    code = (
        "import sys, json, g4splat.render, g4splat.render.raster_config; "
        "from g4splat.render import RasterConfig, RasterBackend; RasterConfig(); "
        "print(json.dumps([m for m in ('torch', 'gsplat') if m in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []


def test_shapes_are_checked_with_clear_errors():
    scene = random_scene(0, 10, 16, 12)
    args = [scene.means, scene.quats, scene.scales, scene.opacities, scene.colors, scene.world_to_camera, scene.K, 16, 12]
    bad = list(args)
    bad[2] = torch.ones(10, 3, dtype=torch.float64)
    with pytest.raises(ValueError, match="scales must have shape"):
        rasterize_surfels(*bad)
    with pytest.raises(ValueError, match=r"colors must be \[N, >=9, 3\]"):
        rasterize_surfels(*args, sh_degree=2)
    with pytest.raises(ValueError, match="features must be"):
        rasterize_surfels(*args, features=torch.ones(3, 2, dtype=torch.float64))
    with pytest.raises(ValueError):
        rasterize_surfels(*args, backend="opengl")


def test_gsplat_backend_refuses_cpu_tensors():
    scene = random_scene(0, 10, 16, 12)
    with pytest.raises(ValueError, match="needs CUDA tensors"):
        rasterize_surfels(
            scene.means, scene.quats, scene.scales, scene.opacities, scene.colors, scene.world_to_camera, scene.K,
            16, 12, backend=RasterBackend.GSPLAT,
        )  # fmt: skip


@pytest.mark.parametrize("backend", ["torch", "cpu"])
def test_densification_signal_is_zero_before_backward_and_set_after(cpu_ext, backend, seed):
    scene = random_scene(seed, 40, 32, 24)
    out = rasterize_surfels(
        scene.means, scene.quats, scene.scales, scene.opacities.clone().requires_grad_(), scene.colors,
        scene.world_to_camera, scene.K, 32, 24, backend=backend,
    )  # fmt: skip
    assert torch.all(out.densification_signal() == 0)
    out.rgb.sum().backward()
    signal = out.densification_signal()
    visible = out.radii > 0
    assert bool((signal[visible] > 0).any()) and bool((signal[~visible] == 0).all())
    ndc = out.densification_signal(ScreenGradScale.NDC)
    torch.testing.assert_close(out.densification_signal(ScreenGradScale.REFERENCE_2DGS), 2 * ndc)
    shift = out.screen_offset.grad
    torch.testing.assert_close(ndc, (shift * torch.tensor([16.0, 12.0], dtype=torch.float64)).norm(dim=-1))
    torch.testing.assert_close(signal, shift.norm(dim=-1))


def test_screen_shift_plus_low_pass_shift_is_the_move_at_fixed_depth(seed):
    """d/d shift (through M) + dL/d mu = dL/d(camera-frame centre) * z / f, exactly."""
    scene = random_scene(seed, 40, 32, 24)
    config = RasterConfig()
    means = scene.means.clone().requires_grad_()
    offset = torch.zeros(40, 2, dtype=torch.float64, requires_grad=True)
    proj = project_surfels(
        means, scene.quats, scene.scales, scene.opacities, scene.world_to_camera, scene.K, 32, 24,
        near=0.01, far=1e10, alpha_min=config.alpha_min, lowpass_radius_px=config.lowpass_radius_px,
        screen_offset=offset,
    )  # fmt: skip
    proj.means2d.retain_grad()
    channels = torch.cat([scene.colors, proj.normals], dim=-1)
    out = composite_torch(proj.means2d, proj.transforms, scene.opacities, channels, proj.rects, proj.depths, 32, 24,
                          config, 0.01)  # fmt: skip
    target = torch.rand(out.channels.shape, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    ((out.channels - target) ** 2).sum().backward()
    R = scene.world_to_camera[:3, :3]
    grad_cam = means.grad @ R.T
    z = proj.depths.detach()
    fx, fy = scene.K[0, 0], scene.K[1, 1]
    assert float(offset.grad.abs().max()) > 0 and float(proj.means2d.grad.abs().max()) > 0
    torch.testing.assert_close(offset.grad[:, 0] + proj.means2d.grad[:, 0], grad_cam[:, 0] * z / fx)
    torch.testing.assert_close(offset.grad[:, 1] + proj.means2d.grad[:, 1], grad_cam[:, 1] * z / fy)


def test_config_section_and_presets():
    assert resolve_config("paper").raster.backend is RasterBackend.GSPLAT
    assert resolve_config("cpu").raster.backend is RasterBackend.CPU
    assert resolve_config("test").raster.backend is RasterBackend.CPU
    config = RasterConfig()
    assert config.alpha_min == pytest.approx(1 / 255)
    assert config.alpha_max == 0.99 and config.transmittance_min == 1e-4 and config.tile_size == 16
    assert config.lowpass_radius_px == pytest.approx(2**0.5 / 2)
    with pytest.raises(ValueError):
        RasterConfig(tile_size=128)
