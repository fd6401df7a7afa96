"""The OpenCLIP ViT-H-14 towers ViewCrafter conditions on (Radford et al. 2021; Cherti et al. 2023).

`TextEncoder` (checkpoint prefix `cond_stage_model.`) gives the 77 tokens of the penultimate
text layer after the final LayerNorm. `ImageEncoder` (prefix `embedder.`) gives all tokens of
the last image layer, before `ln_post`, for the resampler. Module trees and parameter names are
those of open_clip's `CLIP` with the other tower deleted, as the reference builds them (the
image side keeps the text embedding tables it never uses: the checkpoint stores them).
"""

from __future__ import annotations

from collections import OrderedDict

import torch
import torch.nn.functional as F
from torch import nn

from g4splat_inpainter.backends.viewcrafter.config import TextTowerConfig, VisionTowerConfig

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


class SelfAttention(nn.Module):
    """Multi-head self-attention stored as `torch.nn.MultiheadAttention` stores it."""

    def __init__(self, width: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.in_proj_weight = nn.Parameter(torch.empty(3 * width, width))
        self.in_proj_bias = nn.Parameter(torch.empty(3 * width))
        self.out_proj = nn.Linear(width, width)

    def forward(self, x: torch.Tensor, causal: bool) -> torch.Tensor:
        """x: [B, L, width]."""
        b, length, width = x.shape
        qkv = F.linear(x, self.in_proj_weight, self.in_proj_bias)
        q, k, v = qkv.reshape(b, length, 3, self.heads, width // self.heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, k, v, is_causal=causal)
        return self.out_proj(out.transpose(1, 2).reshape(b, length, width))


class ResidualAttentionBlock(nn.Module):
    def __init__(self, width: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        hidden = int(width * mlp_ratio)
        self.ln_1 = nn.LayerNorm(width)
        self.attn = SelfAttention(width, heads)
        self.ln_2 = nn.LayerNorm(width)
        self.mlp = nn.Sequential(
            OrderedDict([("c_fc", nn.Linear(width, hidden)), ("gelu", nn.GELU()), ("c_proj", nn.Linear(hidden, width))])
        )

    def forward(self, x: torch.Tensor, causal: bool) -> torch.Tensor:
        x = x + self.attn(self.ln_1(x), causal)
        return x + self.mlp(self.ln_2(x))


class Transformer(nn.Module):
    def __init__(self, width: int, layers: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.resblocks = nn.ModuleList(ResidualAttentionBlock(width, heads, mlp_ratio) for _ in range(layers))

    def forward(self, x: torch.Tensor, causal: bool = False, skip_last: int = 0) -> torch.Tensor:
        """x: [B, L, width]; `skip_last` final blocks are not run (1: the penultimate layer)."""
        for block in self.resblocks[: len(self.resblocks) - skip_last]:
            x = block(x, causal)
        return x


class _TextTables(nn.Module):
    """The text-side tables of open_clip's `CLIP` (embeddings, final norm, projections)."""

    def __init__(self, text: TextTowerConfig) -> None:
        super().__init__()
        self.token_embedding = nn.Embedding(text.vocab_size, text.width)
        self.positional_embedding = nn.Parameter(torch.empty(text.context_length, text.width))
        self.ln_final = nn.LayerNorm(text.width)
        self.text_projection = nn.Parameter(torch.empty(text.width, text.embed_dim))
        self.logit_scale = nn.Parameter(torch.ones([]))


class OpenCLIPText(_TextTables):
    def __init__(self, text: TextTowerConfig) -> None:
        super().__init__(text)
        self.transformer = Transformer(text.width, text.layers, text.heads, text.mlp_ratio)


class VisionTransformer(nn.Module):
    def __init__(self, vision: VisionTowerConfig) -> None:
        super().__init__()
        grid = vision.image_size // vision.patch_size
        self.conv1 = nn.Conv2d(3, vision.width, vision.patch_size, stride=vision.patch_size, bias=False)
        self.class_embedding = nn.Parameter(torch.empty(vision.width))
        self.positional_embedding = nn.Parameter(torch.empty(grid * grid + 1, vision.width))
        self.ln_pre = nn.LayerNorm(vision.width)
        self.transformer = Transformer(vision.width, vision.layers, vision.heads, vision.mlp_ratio)
        self.ln_post = nn.LayerNorm(vision.width)
        self.proj = nn.Parameter(torch.empty(vision.width, vision.embed_dim))

    def tokens(self, images: torch.Tensor) -> torch.Tensor:
        """[N, 3, S, S] normalised -> [N, 1 + grid^2, width]: the last layer's tokens."""
        patches = self.conv1(images).flatten(2).transpose(1, 2)
        cls = self.class_embedding.to(patches.dtype).expand(patches.shape[0], 1, -1)
        x = torch.cat([cls, patches], dim=1) + self.positional_embedding.to(patches.dtype)
        return self.transformer(self.ln_pre(x))


class OpenCLIPImage(_TextTables):
    def __init__(self, text: TextTowerConfig, vision: VisionTowerConfig) -> None:
        super().__init__(text)
        self.visual = VisionTransformer(vision)


class TextEncoder(nn.Module):
    """Token ids -> text context (the reference's `FrozenOpenCLIPEmbedder`, layer 'penultimate')."""

    def __init__(self, text: TextTowerConfig) -> None:
        super().__init__()
        self.model = OpenCLIPText(text)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        """[B, 77] int64 -> [B, 77, width]."""
        m = self.model
        x = m.token_embedding(tokens) + m.positional_embedding.to(m.token_embedding.weight.dtype)
        return m.ln_final(m.transformer(x, causal=True, skip_last=1))


class ImageEncoder(nn.Module):
    """Images -> image tokens (the reference's `FrozenOpenCLIPImageEmbedderV2`)."""

    def __init__(self, text: TextTowerConfig, vision: VisionTowerConfig) -> None:
        super().__init__()
        self.image_size = vision.image_size
        self.model = OpenCLIPImage(text, vision)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """[N, 3, H, W] in [-1, 1] -> [N, 1 + grid^2, width]."""
        x = antialiased_resize(images.float(), (self.image_size, self.image_size))
        mean, std = (torch.tensor(v, device=x.device)[:, None, None] for v in (CLIP_MEAN, CLIP_STD))
        x = ((x + 1.0) / 2.0 - mean) / std
        return self.model.visual.tokens(x.to(self.model.visual.conv1.weight.dtype))


def antialiased_resize(images: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bicubic resize (corners aligned) after a Gaussian blur when shrinking, as kornia's
    `resize(..., antialias=True)` that the reference uses does.

    Args:
        images: [N, C, H, W] float.
        size: (height, width) of the output.
    Returns:
        [N, C, *size].
    """
    h, w = images.shape[-2:]
    if (h, w) == tuple(size):
        return images
    factors = (h / size[0], w / size[1])
    if max(factors) > 1:
        sigmas = [max((f - 1.0) / 2.0, 0.001) for f in factors]
        kernel_sizes = [int(max(4.0 * s, 3)) for s in sigmas]
        kernel_sizes = [k + 1 if k % 2 == 0 else k for k in kernel_sizes]
        images = _gaussian_blur(images, kernel_sizes, sigmas)
    return F.interpolate(images, size=size, mode="bicubic", align_corners=True)


def _gaussian_blur(images: torch.Tensor, kernel_sizes: list[int], sigmas: list[float]) -> torch.Tensor:
    """Separable Gaussian blur with reflected borders; kernel_sizes and sigmas as (y, x)."""
    n, c, h, w = images.shape
    kernels = []
    for size, sigma in zip(kernel_sizes, sigmas):
        x = torch.arange(size, dtype=images.dtype, device=images.device) - size // 2
        kernel = torch.exp(-(x**2) / (2.0 * sigma**2))
        kernels.append(kernel / kernel.sum())
    ky, kx = kernels
    pad_y, pad_x = kernel_sizes[0] // 2, kernel_sizes[1] // 2
    flat = F.pad(images.reshape(n * c, 1, h, w), (pad_x, pad_x, pad_y, pad_y), mode="reflect")
    flat = F.conv2d(flat, kx.view(1, 1, 1, -1))
    flat = F.conv2d(flat, ky.view(1, 1, -1, 1))
    return flat.reshape(n, c, h, w)
