"""Both backends against finite differences (float64) on tiny random scenes."""

from __future__ import annotations

import pytest
import torch
from render_scenes import clear_random_scene

from g4splat.render import rasterize_surfels

OUTPUTS = [
    "rgb", "alpha", "depth_expected", "depth_median", "normals_camera", "normals_world",
    "normals_from_depth", "distortion", "features",
]  # fmt: skip


@pytest.mark.parametrize("backend", ["torch", "cpu"])
@pytest.mark.parametrize("sh_degree", [None, 1])
def test_gradients_match_finite_differences(cpu_ext, seed, backend, sh_degree):
    # Margins of 1e-3 keep every pair far from the thresholds next to the 1e-6 steps below.
    scene = clear_random_scene(
        seed, 4, 12, 10, sh_degree=sh_degree, n_features=2, background=True, size_px=(2.0, 5.0), margin=1e-3
    )
    generator = torch.Generator().manual_seed(seed)
    weights = {}

    def loss(means, quats, scales, opacities, colors, features):
        out = rasterize_surfels(
            means, quats, scales, opacities, colors, scene.world_to_camera, scene.K, scene.width, scene.height,
            background=scene.background, sh_degree=sh_degree, features=features, backend=backend,
        )  # fmt: skip
        total = means.new_zeros(())
        for name in OUTPUTS:
            image = getattr(out, name)
            if name not in weights:
                weights[name] = torch.rand(image.shape, generator=generator, dtype=torch.float64) - 0.4
            total = total + (weights[name] * image).sum()
        return total

    inputs = [t.detach().clone().requires_grad_() for t in scene.inputs()]
    assert float(loss(*inputs).detach()) != 0.0
    assert torch.autograd.gradcheck(loss, inputs, eps=1e-6, atol=1e-6, rtol=1e-4)
