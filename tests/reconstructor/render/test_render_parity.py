"""The native `cpu` backend against the `torch` reference: images and gradients of every input."""

from __future__ import annotations

import pytest
import torch
from render_scenes import Scene, clear_random_scene, clear_scene, room_scene

from g4splat.render import RasterConfig, rasterize_surfels

IMAGE_FIELDS = [
    "rgb", "alpha", "depth_expected", "depth_median", "normals_camera", "normals_world",
    "normals_from_depth", "distortion",
]  # fmt: skip


def render(scene: Scene, backend: str, inputs: list[torch.Tensor] | None = None, config: RasterConfig | None = None):
    s = scene.with_inputs(inputs) if inputs is not None else scene
    return rasterize_surfels(
        s.means, s.quats, s.scales, s.opacities, s.colors, s.world_to_camera, s.K, s.width, s.height,
        background=s.background, sh_degree=s.sh_degree, features=s.features, backend=backend, config=config,
    )  # fmt: skip


def scalar_loss(out, weights: torch.Generator) -> torch.Tensor:
    """A loss that weighs every output pixel differently, so every gradient path is exercised."""
    total = out.rgb.new_zeros(())
    images = [getattr(out, name) for name in IMAGE_FIELDS] + ([out.features] if out.features is not None else [])
    for image in images:
        w = torch.rand(image.shape, generator=weights, dtype=torch.float64).to(image.dtype) - 0.3
        total = total + (w * image).sum()
    return total


def grads_of(scene: Scene, backend: str, weight_seed: int):
    inputs = [t.detach().clone().requires_grad_() for t in scene.inputs()]
    out = render(scene, backend, inputs)
    loss = scalar_loss(out, torch.Generator().manual_seed(weight_seed))
    loss.backward()
    return out, [t.grad for t in inputs], out.densification_signal()


def assert_close_images(ref, got, atol: float = 1e-4) -> None:
    for name in IMAGE_FIELDS + ["features"]:
        a, b = getattr(ref, name), getattr(got, name)
        if a is None:
            assert b is None
            continue
        a, b = a.detach(), b.detach()
        # Expected depth is a ratio that amplifies float32 rounding where alpha is small, and
        # normals from depth normalise differences of nearly equal depths.
        scale = {"depth_expected": max(1.0, float(a.abs().max())), "normals_from_depth": 10.0}.get(name, 1.0)
        err = float((a - b).abs().max())
        assert err <= atol * scale, f"{name}: max |torch - cpu| = {err:.3g}"
    assert torch.equal(ref.radii, got.radii)


def assert_close_grads(ref: list[torch.Tensor], got: list[torch.Tensor], names: list[str], rtol: float = 1e-3) -> None:
    for name, a, b in zip(names, ref, got, strict=True):
        assert a is not None and b is not None, name
        scale = float(a.abs().max())
        assert scale > 0, f"{name}: zero reference gradient"
        err = (a - b).abs()
        bound = rtol * scale + rtol * a.abs()
        worst = float((err / bound).max())
        assert worst <= 1.0, f"d loss / d {name}: error {float(err.max()):.3g} vs scale {scale:.3g}"


INPUT_NAMES = ["means", "quats", "scales", "opacities", "colors", "features"]

CASES = {
    "rgb": dict(n=250, width=61, height=45),
    "sh3_features_background": dict(n=250, width=48, height=40, sh_degree=3, n_features=4, background=True),
    "sh1_large_surfels": dict(n=60, width=40, height=33, sh_degree=1, size_px=(4.0, 14.0)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_cpu_matches_torch_on_random_scenes(cpu_ext, seed, case):
    scene = clear_random_scene(seed, **CASES[case]).to(torch.float32)
    ref, ref_grads, ref_signal = grads_of(scene, "torch", seed)
    got, got_grads, got_signal = grads_of(scene, "cpu", seed)

    assert float(ref.alpha.detach().max()) > 0.5, "scene should cover the image"
    assert_close_images(ref, got)
    assert_close_grads(ref_grads, got_grads, INPUT_NAMES[: len(ref_grads)])
    assert_close_grads([ref_signal], [got_signal], ["screen shift (densification signal)"])


def test_cpu_matches_torch_on_room_scene(cpu_ext, seed):
    scene = clear_scene(room_scene, seed)
    ref, ref_grads, _ = grads_of(scene, "torch", seed)
    got, got_grads, _ = grads_of(scene, "cpu", seed)
    assert float(ref.alpha.detach().mean()) > 0.5
    assert_close_images(ref, got)
    assert_close_grads(ref_grads, got_grads, INPUT_NAMES[:5])


def test_cpu_is_independent_of_thread_count(cpu_ext, seed):
    scene = clear_random_scene(seed, n=200, width=50, height=37).to(torch.float32)
    runs = []
    for threads in (1, 2, 3):
        inputs = [t.detach().clone().requires_grad_() for t in scene.inputs()]
        out = render(scene, "cpu", inputs, RasterConfig(num_threads=threads))
        scalar_loss(out, torch.Generator().manual_seed(seed)).backward()
        runs.append([out.rgb.detach(), out.distortion.detach()] + [t.grad for t in inputs])
    for other in runs[1:]:
        for a, b in zip(runs[0], other, strict=True):
            assert torch.equal(a, b)
