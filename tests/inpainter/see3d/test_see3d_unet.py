"""The See3D UNet: the published checkpoint's names and shapes, and the released code's outputs."""

from __future__ import annotations

import json

import numpy as np
import torch

from g4splat_inpainter.backends.see3d.unet import MultiViewTransformerBlock, MultiViewUNet
from g4splat_inpainter.backends.see3d.weights import FULL_UNET

FIXTURES = "tests/fixtures"


def test_the_full_size_unet_has_exactly_the_published_keys_and_shapes(repo_root):
    # Derived from the released MultiViewUNetModel on the meta device; sparse and single share it.
    expected = json.loads((repo_root / FIXTURES / "checkpoint_keys" / "see3d_unet.json").read_text())
    with torch.device("meta"):
        model = MultiViewUNet.from_config(FULL_UNET)
    shapes = {name: list(value.shape) for name, value in model.state_dict().items()}
    assert shapes == expected
    assert sum(np.prod(s) for s in shapes.values()) > 865e6  # SD 2.1's UNet, 9 input channels


def _reference_weights(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The rule the reference outputs were recorded with: tensor i of the sorted state dict is
    N(0, 0.2^2) from a generator seeded 1000 + i."""
    state = model.state_dict()
    weights = {}
    for index, name in enumerate(sorted(state)):
        generator = torch.Generator().manual_seed(1000 + index)
        weights[name] = torch.randn(state[name].shape, generator=generator) * 0.2
    return weights


def test_outputs_match_the_released_unet_on_tiny_random_weights(repo_root):
    data = np.load(repo_root / FIXTURES / "see3d" / "unet_tiny_reference.npz")
    model = MultiViewUNet.from_config(json.loads(str(data["config"]))).eval()
    model.load_state_dict(_reference_weights(model), strict=True)
    with torch.no_grad():
        out = model(
            torch.from_numpy(data["x"]),
            torch.from_numpy(data["timesteps"]),
            torch.from_numpy(data["context"]),
            num_frames=int(data["num_frames"]),
        )
    np.testing.assert_allclose(out.numpy(), data["output"], atol=1e-4, rtol=1e-4)


def test_self_attention_spans_the_frames_of_a_sample_and_no_further():
    torch.manual_seed(0)
    block = MultiViewTransformerBlock(dim=16, heads=2, dim_head=8, context_dim=8).eval()
    x = torch.randn(4, 6, 16)  # 2 samples x 2 frames, 6 tokens each
    context = torch.randn(4, 3, 8)
    with torch.no_grad():
        joint = block(x, context, num_frames=2)
        per_frame = block(x, context, num_frames=1)
        first_sample = block(x[:2], context[:2], num_frames=2)
        # The same block over one frame holding both frames' tokens: what "across frames" means.
        tokens = x[:2].reshape(1, 12, 16)
        attended = block.attn1(block.norm1(tokens)) + tokens
        attended = attended.reshape(2, 6, 16)
        attended = block.attn2(block.norm2(attended), context[:2]) + attended
        manual = block.ff(block.norm3(attended)) + attended
    assert (joint - per_frame).abs().max() > 1e-3
    torch.testing.assert_close(joint[:2], first_sample)
    torch.testing.assert_close(joint[:2], manual)
