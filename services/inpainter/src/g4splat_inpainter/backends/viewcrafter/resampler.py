"""The image-embedding resampler: learned queries cross-attend to the CLIP image tokens
(a Perceiver resampler, Alayrac et al. 2022, as IP-Adapter uses it), giving the image context
of the UNet. Names follow the reference's `lvdm/modules/encoders/resampler.py`.
"""

from __future__ import annotations

import torch
from torch import nn

from g4splat_inpainter.backends.viewcrafter.config import ResamplerConfig


class PerceiverAttention(nn.Module):
    """The queries attend to the image tokens and to themselves."""

    def __init__(self, dim: int, dim_head: int, heads: int) -> None:
        super().__init__()
        inner = dim_head * heads
        self.heads = heads
        self.norm1 = nn.LayerNorm(dim)
        self.norm2 = nn.LayerNorm(dim)
        self.to_q = nn.Linear(dim, inner, bias=False)
        self.to_kv = nn.Linear(dim, inner * 2, bias=False)
        self.to_out = nn.Linear(inner, dim, bias=False)

    def forward(self, x: torch.Tensor, latents: torch.Tensor) -> torch.Tensor:
        """x: [B, N, dim] image tokens; latents: [B, Q, dim] -> [B, Q, dim]."""
        x = self.norm1(x)
        latents = self.norm2(latents)
        b, q_len, _ = latents.shape
        split = lambda t: t.reshape(b, t.shape[1], self.heads, -1).transpose(1, 2)  # noqa: E731
        q = split(self.to_q(latents))
        k, v = (split(t) for t in self.to_kv(torch.cat([x, latents], dim=1)).chunk(2, dim=-1))
        # Softmax in float32, as the reference computes it for float16 stability.
        weights = torch.softmax((q @ k.transpose(-2, -1)).float() / q.shape[-1] ** 0.5, dim=-1).to(q.dtype)
        return self.to_out((weights @ v).transpose(1, 2).reshape(b, q_len, -1))


def _feed_forward(dim: int, mult: int) -> nn.Sequential:
    return nn.Sequential(
        nn.LayerNorm(dim), nn.Linear(dim, dim * mult, bias=False), nn.GELU(), nn.Linear(dim * mult, dim, bias=False)
    )


class Resampler(nn.Module):
    """Image tokens -> `num_queries * video_length` context tokens."""

    def __init__(self, config: ResamplerConfig) -> None:
        super().__init__()
        self.latents = nn.Parameter(torch.randn(1, config.num_queries * config.video_length, config.dim) / config.dim**0.5)
        self.proj_in = nn.Linear(config.embedding_dim, config.dim)
        self.proj_out = nn.Linear(config.dim, config.output_dim)
        self.norm_out = nn.LayerNorm(config.output_dim)
        self.layers = nn.ModuleList(
            nn.ModuleList([PerceiverAttention(config.dim, config.dim_head, config.heads), _feed_forward(config.dim, config.ff_mult)])
            for _ in range(config.depth)
        )

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        """[B, N, embedding_dim] -> [B, num_queries * video_length, output_dim]."""
        x = self.proj_in(tokens)
        latents = self.latents.expand(tokens.shape[0], -1, -1)
        for attention, feed_forward in self.layers:
            latents = attention(x, latents) + latents
            latents = feed_forward(latents) + latents
        return self.norm_out(self.proj_out(latents))

