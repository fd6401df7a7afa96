"""The SEVA UNet, with module names that load the published `model.safetensors` strictly.

An SD-2.1-shaped UNet over T frames at once. Every residual block is modulated by the frames'
Plücker rays (a 1x1 convolution of the rays gives a per-pixel scale and shift); every
attention block is a "multi-view transformer": spatial self-attention (within each frame, or
over all frames' tokens at the coarse levels named in `unflatten_names`), cross-attention to
the CLIP image embedding, and a time-mixing block attending across the T frames at each pixel.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from g4splat_inpainter.backends.see3d.unet import Downsample, Upsample
from g4splat_inpainter.backends.seva.config import SevaUNetConfig


def timestep_embedding(timesteps: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding, cosines first (as the SD UNets).

    Args:
        timesteps: [N] (here the denoiser's discrete index, 0..999).
    Returns:
        [N, dim] float32.
    """
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32) / half)
    angles = timesteps.float()[:, None] * freqs.to(timesteps.device)[None]
    embedding = torch.cat([torch.cos(angles), torch.sin(angles)], dim=-1)
    if dim % 2:
        embedding = F.pad(embedding, (0, 1))
    return embedding


class Float32GroupNorm(nn.GroupNorm):
    """GroupNorm computed in float32 whatever the activations' precision."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x.float()).type(x.dtype)


class ResBlock(nn.Module):
    """Norm, SiLU, ray modulation, conv, + timestep embedding, norm, SiLU, conv; residual."""

    def __init__(self, channels: int, emb_channels: int, out_channels: int, dense_in_channels: int) -> None:
        super().__init__()
        self.in_layers = nn.Sequential(
            Float32GroupNorm(32, channels), nn.SiLU(), nn.Conv2d(channels, out_channels, 3, padding=1)
        )
        self.emb_layers = nn.Sequential(nn.SiLU(), nn.Linear(emb_channels, out_channels))
        self.dense_emb_layers = nn.Sequential(nn.Conv2d(dense_in_channels, 2 * channels, 1))
        self.out_layers = nn.Sequential(
            Float32GroupNorm(32, out_channels),
            nn.SiLU(),
            nn.Dropout(0.0),
            nn.Conv2d(out_channels, out_channels, 3, padding=1),
        )
        self.skip_connection = (
            nn.Identity() if out_channels == channels else nn.Conv2d(channels, out_channels, 1)
        )

    def forward(self, x: torch.Tensor, emb: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        """x [N, C, h, w], emb [N, E], rays [N, 6, h', w'] (resized to h, w here)."""
        norm, act, conv = self.in_layers
        h = act(norm(x))
        rays = F.interpolate(rays, size=h.shape[2:], mode="bilinear", align_corners=True)
        scale, shift = self.dense_emb_layers(rays).type(h.dtype).chunk(2, dim=1)
        h = conv(h * (1 + scale) + shift)
        h = h + self.emb_layers(emb).type(h.dtype)[:, :, None, None]
        return self.skip_connection(x) + self.out_layers(h)


class GEGLU(nn.Module):
    def __init__(self, dim_in: int, dim_out: int) -> None:
        super().__init__()
        self.proj = nn.Linear(dim_in, 2 * dim_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        value, gate = self.proj(x).chunk(2, dim=-1)
        return value * F.gelu(gate)


class FeedForward(nn.Module):
    def __init__(self, dim: int, dim_out: int | None = None, mult: int = 4) -> None:
        super().__init__()
        inner = dim * mult
        self.net = nn.Sequential(GEGLU(dim, inner), nn.Dropout(0.0), nn.Linear(inner, dim_out or dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Attention(nn.Module):
    """Multi-head attention through torch's SDPA (no xformers)."""

    def __init__(self, query_dim: int, heads: int, dim_head: int, context_dim: int | None = None) -> None:
        super().__init__()
        inner = heads * dim_head
        self.heads = heads
        self.to_q = nn.Linear(query_dim, inner, bias=False)
        self.to_k = nn.Linear(context_dim or query_dim, inner, bias=False)
        self.to_v = nn.Linear(context_dim or query_dim, inner, bias=False)
        self.to_out = nn.Sequential(nn.Linear(inner, query_dim), nn.Dropout(0.0))

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        """x [B, L, C], context [B, L', C'] (None = self-attention) -> [B, L, C]."""
        source = x if context is None else context

        def heads(t: torch.Tensor) -> torch.Tensor:
            return t.unflatten(-1, (self.heads, -1)).transpose(1, 2)

        out = F.scaled_dot_product_attention(heads(self.to_q(x)), heads(self.to_k(source)), heads(self.to_v(source)))
        return self.to_out(out.transpose(1, 2).flatten(2))


class TransformerBlock(nn.Module):
    """Pre-norm self-attention, cross-attention, GEGLU feed-forward; each residual."""

    def __init__(self, dim: int, heads: int, dim_head: int, context_dim: int) -> None:
        super().__init__()
        self.attn1 = Attention(dim, heads, dim_head)
        self.ff = FeedForward(dim)
        self.attn2 = Attention(dim, heads, dim_head, context_dim=context_dim)
        self.norm1 = nn.LayerNorm(dim)
        self.norm2 = nn.LayerNorm(dim)
        self.norm3 = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        x = x + self.attn1(self.norm1(x))
        x = x + self.attn2(self.norm2(x), context)
        return x + self.ff(self.norm3(x))


class TimeMixBlock(nn.Module):
    """Attention across the T frames at each pixel.

    The reference's last feed-forward has no residual: its output is the block's, and the
    caller adds it to the spatial branch.
    """

    def __init__(self, dim: int, heads: int, dim_head: int, context_dim: int) -> None:
        super().__init__()
        inner = heads * dim_head
        self.norm_in = nn.LayerNorm(dim)
        self.ff_in = FeedForward(dim, dim_out=inner)
        self.attn1 = Attention(inner, heads, dim_head)
        self.ff = FeedForward(inner, dim_out=dim)
        self.attn2 = Attention(inner, heads, dim_head, context_dim=context_dim)
        self.norm1 = nn.LayerNorm(inner)
        self.norm2 = nn.LayerNorm(inner)
        self.norm3 = nn.LayerNorm(inner)

    def forward(self, x: torch.Tensor, context: torch.Tensor, num_frames: int) -> torch.Tensor:
        """x [B*T, S, C] -> [B*T, S, C]; context [B*S, 1, D] (the first frame's embedding)."""
        bt, s, c = x.shape
        x = x.reshape(bt // num_frames, num_frames, s, c).transpose(1, 2).reshape(-1, num_frames, c)
        x = x + self.ff_in(self.norm_in(x))
        x = x + self.attn1(self.norm1(x))
        x = x + self.attn2(self.norm2(x), context)
        x = self.ff(self.norm3(x))
        return x.reshape(bt // num_frames, s, num_frames, c).transpose(1, 2).reshape(bt, s, c)


class MultiviewTransformer(nn.Module):
    """GroupNorm, linear in, (spatial block + time-mixing block) x depth, linear out; residual."""

    def __init__(
        self, channels: int, heads: int, dim_head: int, name: str, depth: int, context_dim: int, all_frames: bool
    ) -> None:
        super().__init__()
        inner = heads * dim_head
        self.name = name
        self.all_frames = all_frames
        self.norm = nn.GroupNorm(32, channels, eps=1e-6)
        self.proj_in = nn.Linear(channels, inner)
        self.transformer_blocks = nn.ModuleList(
            TransformerBlock(inner, heads, dim_head, context_dim) for _ in range(depth)
        )
        self.proj_out = nn.Linear(inner, channels)
        self.time_mix_blocks = nn.ModuleList(TimeMixBlock(inner, heads, dim_head, context_dim) for _ in range(depth))

    def forward(self, x: torch.Tensor, context: torch.Tensor, num_frames: int) -> torch.Tensor:
        """x [B*T, C, h, w], context [B*T, 1, D] -> [B*T, C, h, w]."""
        bt, _, h, w = x.shape
        first = context[::num_frames]
        time_context = first.repeat_interleave(h * w, dim=0)
        spatial_context = first if self.all_frames else context
        tokens = self.proj_in(self.norm(x).flatten(2).transpose(1, 2))
        for block, mix in zip(self.transformer_blocks, self.time_mix_blocks):
            if self.all_frames:
                spatial = block(tokens.reshape(bt // num_frames, num_frames * h * w, -1), spatial_context)
                spatial = spatial.reshape(bt, h * w, -1)
            else:
                spatial = block(tokens, spatial_context)
            tokens = spatial + mix(spatial, time_context, num_frames)
        return x + self.proj_out(tokens).transpose(1, 2).reshape(x.shape)


class UNetStage(nn.Sequential):
    """A run of layers; each gets the inputs its kind takes."""

    def forward(  # type: ignore[override]
        self, x: torch.Tensor, emb: torch.Tensor, context: torch.Tensor, rays: torch.Tensor, num_frames: int
    ) -> torch.Tensor:
        for layer in self:
            if isinstance(layer, ResBlock):
                x = layer(x, emb, rays)
            elif isinstance(layer, MultiviewTransformer):
                x = layer(x, context, num_frames)
            else:
                x = layer(x)
        return x


class SevaUNet(nn.Module):
    """The denoising network.

    `forward(x, t, context, rays, num_frames)`:
        x: [B*T, in_channels, h, w], the scaled noisy latent, the input-frame mask and the rays.
        t: [B*T] discrete noise index.
        context: [B*T, 1, context_dim] CLIP image embedding per frame.
        rays: [B*T, 6, h, w] Plücker rays (directions, moments).
    Returns [B*T, out_channels, h, w], the network output (the denoiser scales it).
    """

    def __init__(self, config: SevaUNetConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        emb_dim = 4 * c.model_channels
        self.time_embed = nn.Sequential(
            nn.Linear(c.model_channels, emb_dim), nn.SiLU(), nn.Linear(emb_dim, emb_dim)
        )

        def transformer(channels: int, name: str, depth: int) -> MultiviewTransformer:
            return MultiviewTransformer(
                channels,
                channels // c.num_head_channels,
                c.num_head_channels,
                name=name,
                depth=depth,
                context_dim=c.context_dim,
                all_frames=name in c.unflatten_names,
            )

        def resblock(channels: int, out: int) -> ResBlock:
            return ResBlock(channels, emb_dim, out, c.dense_in_channels)

        self.input_blocks = nn.ModuleList(
            [UNetStage(nn.Conv2d(c.in_channels, c.model_channels, 3, padding=1))]
        )
        skips = [c.model_channels]
        ch, ds = c.model_channels, 1
        for level, mult in enumerate(c.channel_mult):
            for _ in range(c.num_res_blocks):
                layers: list[nn.Module] = [resblock(ch, mult * c.model_channels)]
                ch = mult * c.model_channels
                if ds in c.attention_resolutions:
                    layers.append(transformer(ch, f"input_ds{ds}", c.transformer_depth[level]))
                self.input_blocks.append(UNetStage(*layers))
                skips.append(ch)
            if level != len(c.channel_mult) - 1:
                self.input_blocks.append(UNetStage(Downsample(ch)))
                skips.append(ch)
                ds *= 2

        self.middle_block = UNetStage(
            resblock(ch, ch), transformer(ch, f"middle_ds{ds}", c.transformer_depth[-1]), resblock(ch, ch)
        )

        self.output_blocks = nn.ModuleList()
        for level, mult in reversed(list(enumerate(c.channel_mult))):
            for i in range(c.num_res_blocks + 1):
                layers = [resblock(ch + skips.pop(), mult * c.model_channels)]
                ch = mult * c.model_channels
                if ds in c.attention_resolutions:
                    layers.append(transformer(ch, f"output_ds{ds}", c.transformer_depth[level]))
                if level and i == c.num_res_blocks:
                    layers.append(Upsample(ch))
                    ds //= 2
                self.output_blocks.append(UNetStage(*layers))

        self.out = nn.Sequential(
            Float32GroupNorm(32, ch), nn.SiLU(), nn.Conv2d(c.model_channels, c.out_channels, 3, padding=1)
        )

    def forward(
        self, x: torch.Tensor, t: torch.Tensor, context: torch.Tensor, rays: torch.Tensor, num_frames: int
    ) -> torch.Tensor:
        if x.shape[0] % num_frames:
            raise ValueError(f"batch of {x.shape[0]} frames is not a multiple of num_frames={num_frames}")
        emb = self.time_embed(timestep_embedding(t, self.config.model_channels).to(x.dtype))
        skips = []
        h = x
        for stage in self.input_blocks:
            h = stage(h, emb, context, rays, num_frames)
            skips.append(h)
        h = self.middle_block(h, emb, context, rays, num_frames)
        for stage in self.output_blocks:
            h = stage(torch.cat([h, skips.pop()], dim=1), emb, context, rays, num_frames)
        return self.out(h.type(x.dtype))
