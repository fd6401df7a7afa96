"""The attention layers of the video UNet: spatial transformers (self-attention, then
cross-attention to text and, through separate keys and values, to image tokens) and temporal
transformers (self-attention along the frames of each pixel).

Parameter names follow DynamiCrafter's `lvdm/modules/attention.py`, so its checkpoints load
strictly. Attention runs through `torch.nn.functional.scaled_dot_product_attention`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from g4splat_inpainter.backends.see3d.unet import FeedForward
from g4splat_inpainter.backends.viewcrafter.config import TEXT_TOKENS


def multihead_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, heads: int) -> torch.Tensor:
    """Softmax attention with `heads` heads.

    Args:
        q: [B, Lq, heads * d] queries.
        k: [B, Lk, heads * d] keys.
        v: [B, Lk, heads * d] values.
    Returns:
        [B, Lq, heads * d].
    """
    batch, length, inner = q.shape
    split = lambda t: t.reshape(batch, t.shape[1], heads, inner // heads).transpose(1, 2)  # noqa: E731
    out = F.scaled_dot_product_attention(split(q), split(k), split(v))
    return out.transpose(1, 2).reshape(batch, length, inner)


class CrossAttention(nn.Module):
    """Attention of `x` to itself (no context) or to the text tokens of a context.

    With `image_cross_attention`, the tokens after the first 77 of the context are image tokens:
    they get their own keys and values (`to_k_ip`, `to_v_ip`), and their attention output is
    added to the text attention's (IP-Adapter's decoupled cross-attention, scale 1).
    """

    def __init__(
        self,
        query_dim: int,
        context_dim: int | None = None,
        heads: int = 8,
        dim_head: int = 64,
        image_cross_attention: bool = False,
    ) -> None:
        super().__init__()
        inner = heads * dim_head
        context_dim = context_dim or query_dim
        self.heads = heads
        self.to_q = nn.Linear(query_dim, inner, bias=False)
        self.to_k = nn.Linear(context_dim, inner, bias=False)
        self.to_v = nn.Linear(context_dim, inner, bias=False)
        self.to_out = nn.Sequential(nn.Linear(inner, query_dim), nn.Dropout(0.0))
        self.image_cross_attention = image_cross_attention
        if image_cross_attention:
            self.to_k_ip = nn.Linear(context_dim, inner, bias=False)
            self.to_v_ip = nn.Linear(context_dim, inner, bias=False)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        """x: [B, L, query_dim]; context: [B, 77 (+ image tokens), context_dim] or None."""
        q = self.to_q(x)
        if context is None:
            return self.to_out(multihead_attention(q, self.to_k(x), self.to_v(x), self.heads))
        text = context[:, :TEXT_TOKENS]
        out = multihead_attention(q, self.to_k(text), self.to_v(text), self.heads)
        if self.image_cross_attention:
            image = context[:, TEXT_TOKENS:]
            out = out + multihead_attention(q, self.to_k_ip(image), self.to_v_ip(image), self.heads)
        return self.to_out(out)


class BasicTransformerBlock(nn.Module):
    """Pre-norm self-attention, attention to the context (self-attention again without one),
    feed-forward."""

    def __init__(
        self, dim: int, heads: int, dim_head: int, context_dim: int | None = None, image_cross_attention: bool = False
    ) -> None:
        super().__init__()
        self.attn1 = CrossAttention(dim, heads=heads, dim_head=dim_head)
        self.ff = FeedForward(dim)
        self.attn2 = CrossAttention(
            dim, context_dim=context_dim, heads=heads, dim_head=dim_head, image_cross_attention=image_cross_attention
        )
        self.norm1 = nn.LayerNorm(dim)
        self.norm2 = nn.LayerNorm(dim)
        self.norm3 = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        x = self.attn1(self.norm1(x)) + x
        x = self.attn2(self.norm2(x), context) + x
        return self.ff(self.norm3(x)) + x


class SpatialTransformer(nn.Module):
    """Transformer over the pixels of each frame, attending to the text and image context."""

    def __init__(self, channels: int, heads: int, dim_head: int, depth: int, context_dim: int) -> None:
        super().__init__()
        inner = heads * dim_head
        self.norm = nn.GroupNorm(32, channels, eps=1e-6)
        self.proj_in = nn.Linear(channels, inner)
        self.transformer_blocks = nn.ModuleList(
            BasicTransformerBlock(inner, heads, dim_head, context_dim=context_dim, image_cross_attention=True)
            for _ in range(depth)
        )
        self.proj_out = nn.Linear(inner, channels)

    def forward(self, x: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """x: [B*T, C, H, W]; context: [B*T, L, context_dim]."""
        n, c, h, w = x.shape
        tokens = self.proj_in(self.norm(x).flatten(2).transpose(1, 2))
        for block in self.transformer_blocks:
            tokens = block(tokens, context)
        return self.proj_out(tokens).transpose(1, 2).reshape(n, c, h, w) + x


class TemporalTransformer(nn.Module):
    """Transformer along the frames of each pixel (self-attention only, no causal mask).

    `use_linear` selects linear projections in and out (the UNet's levels) or 1x1 convolutions
    (the attention after the input convolution); both compute the same map, their weights are
    stored in different shapes.
    """

    def __init__(self, channels: int, heads: int, dim_head: int, depth: int, use_linear: bool) -> None:
        super().__init__()
        inner = heads * dim_head
        self.use_linear = use_linear
        self.norm = nn.GroupNorm(32, channels, eps=1e-6)
        if use_linear:
            self.proj_in = nn.Linear(channels, inner)
            self.proj_out = nn.Linear(inner, channels)
        else:
            self.proj_in = nn.Conv1d(channels, inner, 1)
            self.proj_out = nn.Conv1d(inner, channels, 1)
        self.transformer_blocks = nn.ModuleList(BasicTransformerBlock(inner, heads, dim_head) for _ in range(depth))

    def _project(self, layer: nn.Module, tokens: torch.Tensor) -> torch.Tensor:
        if self.use_linear:
            return layer(tokens)
        return F.linear(tokens, layer.weight[..., 0], layer.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, C, T, H, W] -> [B, C, T, H, W]."""
        b, c, t, h, w = x.shape
        tokens = self.norm(x).permute(0, 3, 4, 2, 1).reshape(b * h * w, t, c)
        tokens = self._project(self.proj_in, tokens)
        for block in self.transformer_blocks:
            tokens = block(tokens)
        tokens = self._project(self.proj_out, tokens)
        return tokens.reshape(b, h, w, t, c).permute(0, 4, 3, 1, 2) + x
