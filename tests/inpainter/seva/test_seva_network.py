"""The SEVA network and its maths against the published architecture and the upstream code.

`seva_model.json` (key -> shape of the published `model.safetensors`) and
`upstream_tiny_parity.npz` (inputs and outputs of the upstream code on the tiny random model
of `random_state_dict(seed=3)`) were recorded in a scratch folder from
Stability-AI/stable-virtual-camera; no upstream code is in this repository.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from g4splat_inpainter.backends.seva.cameras import normalise_cameras, plucker_rays
from g4splat_inpainter.backends.seva.config import SevaSampling, SevaUNetConfig
from g4splat_inpainter.backends.seva.sampler import (
    Conditioning,
    DiscreteDenoiser,
    euler_sample,
    multiview_scales,
    sampling_sigmas,
    training_sigmas,
)
from g4splat_inpainter.backends.seva.unet import SevaUNet
from g4splat_inpainter.backends.seva.weights import expected_unet_shapes, random_state_dict


@pytest.fixture(scope="module")
def upstream(repo_root):
    with np.load(repo_root / "tests" / "fixtures" / "seva" / "upstream_tiny_parity.npz") as data:
        return {k: torch.from_numpy(data[k]) for k in data.files}


@pytest.fixture(scope="module")
def tiny_unet():
    config = SevaUNetConfig.tiny()
    model = SevaUNet(config).eval()
    model.load_state_dict(random_state_dict(expected_unet_shapes(config), seed=3), strict=True)
    return model


def test_full_size_state_dict_matches_the_published_checkpoint_keys(repo_root):
    published = json.loads((repo_root / "tests" / "fixtures" / "checkpoint_keys" / "seva_model.json").read_text())
    with torch.device("meta"):
        model = SevaUNet(SevaUNetConfig())
    ours = {k: list(v.shape) for k, v in model.state_dict().items()}

    assert sorted(set(published) - set(ours)) == []
    assert sorted(set(ours) - set(published)) == []
    assert {k: v for k, v in ours.items() if published[k] != v} == {}
    assert sum(torch.Size(s).numel() for s in ours.values()) == pytest.approx(1.264e9, rel=1e-3)


def test_unet_forward_matches_upstream(upstream, tiny_unet):
    with torch.no_grad():
        out = tiny_unet(
            upstream["unet_x"], upstream["unet_t"], upstream["unet_context"], upstream["unet_rays"], num_frames=3
        )
    torch.testing.assert_close(out, upstream["unet_out"], rtol=1e-4, atol=1e-4)


def test_sigmas_match_upstream(upstream):
    sampling = SevaSampling()
    torch.testing.assert_close(training_sigmas(sampling), upstream["training_sigmas"], rtol=1e-6, atol=0)
    for steps in (50, 7):
        torch.testing.assert_close(
            sampling_sigmas(sampling, steps), upstream[f"sampling_sigmas_{steps}"], rtol=1e-6, atol=0
        )


def test_camera_normalisation_and_plucker_rays_match_upstream(upstream):
    c2w = normalise_cameras(upstream["cam_c2w"], upstream["cam_c2w"], camera_scale=2.0)
    torch.testing.assert_close(c2w, upstream["cam_norm_c2w"], rtol=1e-4, atol=1e-5)
    assert torch.linalg.norm(c2w[0, :3, 3]).item() == pytest.approx(2.0, rel=1e-5)
    rays = plucker_rays(c2w, upstream["cam_K"], 8, 8)
    torch.testing.assert_close(rays, upstream["cam_plucker"], rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(torch.linalg.norm(rays[:, :3], dim=1), torch.ones(5, 8, 8))


def test_multiview_cfg_scales_match_upstream(upstream):
    scales = multiview_scales(2.0, 1.2, upstream["cfg_c2w"], upstream["cfg_K"], upstream["cfg_mask"].bool())
    torch.testing.assert_close(scales, upstream["cfg_scales"].float())
    assert scales.tolist() == pytest.approx([1.2, 1.2, 2.0, 1.2, 2.0])


def test_euler_sampler_with_multiview_cfg_matches_upstream(upstream, tiny_unet):
    T, h, w = 3, 8, 8
    mask = upstream["s_mask"].bool()
    rays = upstream["s_rays"]
    replace = torch.zeros(T, 4, h, w)
    replace[mask] = upstream["s_latent"]
    mask_map = mask.float()[:, None, None, None]
    cond = Conditioning(
        context=upstream["s_embedding"].expand(T, 1, -1),
        concat=torch.cat([mask_map.expand(T, 1, h, w), rays], 1),
        rays=rays,
        replace=replace,
        replace_mask=mask_map,
    )
    uncond = Conditioning(
        context=torch.zeros(T, 1, 32),
        concat=torch.cat([torch.zeros(T, 1, h, w), rays], 1),
        rays=rays,
        replace=torch.zeros_like(replace),
        replace_mask=torch.zeros_like(mask_map),
    )
    sampling = SevaSampling()
    generator = torch.Generator().manual_seed(int(upstream["s_noise_seed"]))
    noise = torch.randn((T, 4, h, w), generator=generator)
    scales = multiview_scales(2.0, sampling.cfg_min, upstream["s_c2w"], upstream["s_K"], mask)

    def network(x, idx, context, r):
        return tiny_unet(x, idx, context, r, num_frames=T)

    steps = []
    with torch.no_grad():
        z = euler_sample(
            network, DiscreteDenoiser(sampling), noise, cond, uncond, sampling_sigmas(sampling, 4), scales,
            generator=generator, on_step=lambda i, n: steps.append((i, n)),
        )  # fmt: skip
    torch.testing.assert_close(z, upstream["s_out"], rtol=1e-4, atol=1e-4 * upstream["s_out"].abs().max().item())
    assert steps == [(1, 4), (2, 4), (3, 4), (4, 4)]


def test_denoiser_keeps_the_input_frames_clean():
    """The input frames' latents replace the noisy ones before the network sees them: with a
    network that outputs zero, the denoised input frame is its clean latent."""
    sampling = SevaSampling()
    T = 2
    clean = torch.randn(1, 4, 4, 4)
    cond = Conditioning(
        context=torch.zeros(T, 1, 8),
        concat=torch.zeros(T, 7, 4, 4),
        rays=torch.zeros(T, 6, 4, 4),
        replace=torch.cat([clean, torch.zeros(1, 4, 4, 4)]),
        replace_mask=torch.tensor([1.0, 0.0])[:, None, None, None],
    )
    noisy = torch.randn(T, 4, 4, 4) * 10
    out = DiscreteDenoiser(sampling)(lambda x, i, c, r: torch.zeros(x.shape[0], 4, 4, 4), noisy, torch.full((T,), 5.0), cond)
    torch.testing.assert_close(out[0], clean[0])
    torch.testing.assert_close(out[1], noisy[1])


def test_unet_refuses_a_batch_that_is_not_whole_sequences(tiny_unet):
    with pytest.raises(ValueError, match="multiple of num_frames"):
        tiny_unet(torch.zeros(4, 11, 8, 8), torch.zeros(4), torch.zeros(4, 1, 32), torch.zeros(4, 6, 8, 8), num_frames=3)
