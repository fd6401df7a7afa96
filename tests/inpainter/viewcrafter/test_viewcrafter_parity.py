"""Our ViewCrafter against the reference code's outputs, recorded on the tiny model.

`tests/fixtures/viewcrafter/tiny_reference.npz` holds inputs and outputs of the reference
(Drexubery/ViewCrafter's `lvdm` modules, open_clip 2.17.1, kornia 0.6.12) run in a scratch
folder with the weights `init_random(ViewCrafterModel(TINY), 0)` gives, which the reference's
tiny `VIPLatentDiffusion` loaded strictly. Tolerance: 1e-4 absolute for every quantity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from g4splat_inpainter.backends.viewcrafter.clip import antialiased_resize  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.config import TINY  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.model import ViewCrafterModel, init_random  # noqa: E402

REFERENCE = Path(__file__).parents[2] / "fixtures" / "viewcrafter" / "tiny_reference.npz"
ATOL = 1e-4


@pytest.fixture(scope="module")
def ref() -> dict[str, np.ndarray]:
    return dict(np.load(REFERENCE))


@pytest.fixture(scope="module")
def model() -> ViewCrafterModel:
    torch.manual_seed(0)
    m = ViewCrafterModel(TINY).eval()
    init_random(m, 0)
    return m


def _close(actual: torch.Tensor, expected: np.ndarray) -> None:
    assert tuple(actual.shape) == expected.shape
    np.testing.assert_allclose(actual.detach().numpy(), expected, atol=ATOL, rtol=0)


@pytest.mark.parametrize("context", ["shared", "perframe"])
def test_unet_matches_the_reference(model, ref, context):
    """'perframe': 16 image tokens per frame, split per frame as the 16-frame model's."""
    with torch.no_grad():
        out = model.unet(
            torch.from_numpy(ref[f"unet_{context}_x"]),
            torch.from_numpy(ref["unet_t"]),
            torch.from_numpy(ref[f"unet_{context}_context"]),
            torch.tensor([10]),
        )
    assert float(out.abs().mean()) > 1e-3
    _close(out, ref[f"unet_{context}_out"])


def test_autoencoder_matches_the_reference(model, ref):
    with torch.no_grad():
        _close(model.first_stage_model.encode(torch.from_numpy(ref["vae_images"])), ref["vae_mean"])
        _close(model.first_stage_model.decode(torch.from_numpy(ref["vae_z"])), ref["vae_decoded"])


def test_text_tower_gives_the_reference_penultimate_layer(model, ref):
    with torch.no_grad():
        _close(model.cond_stage_model(torch.from_numpy(ref["text_tokens"])), ref["text_out"])


def test_image_tower_and_resampler_match_the_reference(model, ref):
    with torch.no_grad():
        tokens = model.embedder(torch.from_numpy(ref["vae_images"]))
        _close(tokens, ref["image_tokens"])
        _close(model.image_proj_model(tokens), ref["resampler_out"])


def test_antialiased_shrink_matches_kornia(ref):
    yy, xx = torch.meshgrid(torch.arange(150.0), torch.arange(250.0), indexing="ij")
    smooth = torch.sin(yy / 7.0) * torch.cos(xx / 5.0) + 0.3 * torch.sin((xx + 2 * yy) / 3.0)
    _close(antialiased_resize(smooth[None, None], (64, 64)), ref["resize_out"])


def test_whole_sampler_matches_the_reference(model, ref):
    """3 trailing DDIM steps, eta 1, CFG 7.5 rescaled 0.7, the same seed: every random draw
    (posterior samples per frame, initial noise, step noise) is taken in the reference's order.
    The reference clamps the decoded frames to [-1, 1] after `image_guided_synthesis`."""
    tokens = torch.from_numpy(ref["text_tokens"])
    with torch.no_grad():
        text = model.cond_stage_model(tokens[:1])
        uncond = model.cond_stage_model(tokens[1:])
    generator = torch.Generator().manual_seed(int(ref["sample_seed"]))
    out = model.sample(
        torch.from_numpy(ref["sample_video"]), text, uncond, steps=int(ref["sample_steps"]), guidance_scale=7.5, generator=generator
    )
    _close(out, np.clip(ref["sample_out"], -1.0, 1.0))
